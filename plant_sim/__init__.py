"""plant_sim package.

``MODE`` is "pure" or "compiled": which build of the physics step (bench.py and the models it
calls) and of the process loop (process.py) this process runs; BRDCT_COMPILED=1 selects the mypyc build of ``brdct compile``, as for
the firmware (brdct_common/build_mode.py).
"""
from brdct_common.build_mode import select as _select

MODE = _select(__path__, "plant_sim")
