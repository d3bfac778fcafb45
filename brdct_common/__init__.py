"""brdct_common package.

``MODE`` is "pure" or "compiled": which build of the receive supervision (rx_monitor,
e2e_state_machine) this process runs; BRDCT_COMPILED=1 selects the mypyc build of ``brdct
compile``, as for the firmware and the plant (brdct_common/build_mode.py). "refused" if the build
was refused: the package still imports (build_mode lives here), its compiled modules then do not.
"""
from brdct_common.build_mode import select_deferred as _select_deferred

MODE = _select_deferred(__path__, "brdct_common")
