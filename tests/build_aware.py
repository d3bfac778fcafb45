"""What a test may expect of the build it runs on: pure Python (the default), or the mypyc build
of the tick's modules that ``BRDCT_COMPILED=1`` selects (brdct_common/build_mode.py,
docs/speed_notes.md).

A compiled class checks the declared types of its arguments and attributes itself, before the
project's own validation runs: a wrongly *typed* value is still refused, but with mypyc's
TypeError, which names the expected type ("int object expected; got float") and not the field.
Values of the right type reach the project's checks in both builds, so range and consistency
messages are the same. One thing is lost: a bool given for an ``int`` attribute of a compiled
class is stored as the int 0 or 1 before any check can see that it was a bool (PhaseLimits'
gear numbers; no file or frame reaches them, only code). Compiled classes have no ``__slots__`` (mypyc lists their attributes in
``__mypyc_attrs__``), and their methods are builtin methods that a monkeypatch on the class does
not replace (tests that need that are marked ``pure_only``, tests/conftest.py).
"""
from __future__ import annotations

import re
from contextlib import contextmanager

import pytest

import firmware_py

COMPILED = firmware_py.MODE == "compiled"
_MYPYC_TYPE_ERROR = re.compile(r"object expected; got ")


@contextmanager
def refused(exc, match: str):
    """``pytest.raises(exc, match=match)``; in the compiled build a mypyc type-check TypeError is
    accepted too (the value is refused, the message names the type instead of the field)."""
    excs = exc if isinstance(exc, tuple) else (exc,)
    with pytest.raises(excs + (TypeError,) if COMPILED else excs) as info:
        yield info
    msg = str(info.value)
    if re.search(match, msg):
        return
    if COMPILED and info.type is TypeError and _MYPYC_TYPE_ERROR.search(msg):
        return
    raise AssertionError(f"refused with {info.type.__name__}: {msg!r}, which matches neither "
                         f"{match!r} nor (compiled build) a mypyc type check")


def attribute_names(cls) -> tuple:
    """The instance attributes a slotted class declares, in either build."""
    names = getattr(cls, "__slots__", None)
    if names is None:
        names = cls.__mypyc_attrs__
    return tuple(names)
