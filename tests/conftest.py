"""Suite-wide: the ``pure_only`` marker. A test so marked inspects or patches something that a
mypyc-compiled build (``BRDCT_COMPILED=1``, tests/build_aware.py) fixes at build time, e.g. it
monkeypatches a method of a compiled class, which the compiled code never looks up again. It is
skipped, with the marker's reason, when the suite runs on that build; CI runs the suite in pure
Python, where every such test runs."""
from __future__ import annotations

import pytest

from build_aware import COMPILED


def pytest_collection_modifyitems(config, items):
    if not COMPILED:
        return
    for item in items:
        m = item.get_closest_marker("pure_only")
        if m is not None:
            why = m.args[0] if m.args else "needs the pure-Python build"
            item.add_marker(pytest.mark.skip(reason=f"pure Python only: {why}"))
