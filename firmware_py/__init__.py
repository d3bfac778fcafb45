"""firmware_py package.

``MODE`` is "pure" or "compiled": which build of the tick modules this process runs
(BRDCT_COMPILED=1 selects the mypyc build of ``brdct compile``; brdct_common/build_mode.py).
"""
from brdct_common.build_mode import select as _select

MODE = _select(__path__, "firmware_py")
