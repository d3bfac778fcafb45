"""SecurityAccess (UDS 0x27, level 1) and the XCP seed and key: seeds, a pluggable key
algorithm, counted and delayed wrong keys, lockout.

The key algorithm is configured outside the repository: a TOML file given with
``brdct firmware --security FILE`` (or ``$BRDCT_SECURITY_CONFIG``) names it as
``algorithm = "package.module:function"``; the function takes ``(seed: bytes, level: int)`` and
returns the key bytes. Without a file the bench runs the documented development algorithm
:func:`development_key` (docs/diagnostics.md), which is public and protects nothing: it keeps
a tester from writing by accident, not an attacker out.
"""
from __future__ import annotations

import importlib
import os
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from brdct_common.paramfile import ParamError

DEV_CONSTANT = 0x42524443          # "BRDC"
SEED_BYTES = 4


def development_key(seed: bytes, level: int) -> bytes:
    """Development key of the bench: each seed byte XOR the matching byte of 0x42524443
    ("BRDC", repeated), plus the level, modulo 256."""
    c = DEV_CONSTANT.to_bytes(4, "big")
    return bytes(((b ^ c[i % 4]) + level) & 0xFF for i, b in enumerate(seed))


@dataclass(frozen=True)
class SecurityConfig:
    algorithm: Callable[[bytes, int], bytes] = development_key
    algorithm_name: str = "development_key"
    max_attempts: int = 3          # wrong keys before the lockout
    lockout_s: float = 10.0        # delay after the lockout, wall time [s]
    source: str = ""


def resolve_algorithm(spec: str, where: str) -> Callable[[bytes, int], bytes]:
    """``package.module:function`` -> the callable (ParamError naming ``where`` if not found)."""
    module, _, func = spec.partition(":")
    if not module or not func:
        raise ParamError(f"{where}: algorithm {spec!r} is not 'package.module:function'")
    try:
        fn = getattr(importlib.import_module(module), func)
    except (ImportError, AttributeError) as exc:
        raise ParamError(f"{where}: algorithm {spec!r} cannot be loaded ({exc})") from None
    if not callable(fn):
        raise ParamError(f"{where}: algorithm {spec!r} is not callable")
    return fn


def load_security_config(path: str | Path | None = None) -> SecurityConfig:
    """The security configuration from ``path`` or ``$BRDCT_SECURITY_CONFIG``; none: development."""
    if path is None:
        path = os.environ.get("BRDCT_SECURITY_CONFIG") or None
    if path is None:
        return SecurityConfig()
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except OSError as exc:
        raise ParamError(f"{p}: cannot read security configuration ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParamError(f"{p}: not TOML ({exc})") from None
    unknown = set(data) - {"algorithm", "max_attempts", "lockout_s"}
    if unknown:
        raise ParamError(f"{p}: unknown field(s) {', '.join(sorted(unknown))}")
    spec = data.get("algorithm", "firmware_py.diagnostics.security:development_key")
    if not isinstance(spec, str):
        raise ParamError(f"{p}: field 'algorithm' = {spec!r} is not a string")
    attempts = data.get("max_attempts", 3)
    if not isinstance(attempts, int) or not 1 <= attempts <= 255:
        raise ParamError(f"{p}: field 'max_attempts' = {attempts!r} is not an integer 1..255")
    lockout = data.get("lockout_s", 10.0)
    if not isinstance(lockout, (int, float)) or not 0.0 <= lockout <= 86400.0:
        raise ParamError(f"{p}: field 'lockout_s' = {lockout!r} is not 0..86400 s")
    return SecurityConfig(resolve_algorithm(spec, f"{p}: field 'algorithm'"), spec, attempts,
                          float(lockout), str(p))


# results of SecurityGate.check_key
KEY_OK = 0
KEY_INVALID = 1         # wrong key, attempts left (UDS NRC 0x35)
KEY_LOCKED_OUT = 2      # wrong key, attempts exhausted (NRC 0x36)
KEY_SEQUENCE = 3        # no seed outstanding (NRC 0x24)
KEY_DELAY = 4           # lockout delay not expired (NRC 0x37)


class SecurityGate:
    """Seed/key state of one protocol (UDS or XCP). Wall time (``clock``), not firmware time:
    the delay is what the tester waits, in lockstep as in real time."""

    def __init__(self, cfg: SecurityConfig, clock=time.monotonic, random_bytes=os.urandom):
        self.cfg = cfg
        self.clock = clock
        self.random_bytes = random_bytes
        self.unlocked = False
        self.failed_attempts = 0
        self.wrong_keys = 0                 # total, for the summary
        self.lockouts = 0
        self._seed: bytes | None = None
        self._level = 0
        self._locked_until = 0.0

    def lock(self) -> None:
        self.unlocked = False
        self._seed = None

    def delay_active(self) -> bool:
        return self.clock() < self._locked_until

    @property
    def pending_level(self) -> int | None:
        """The level (UDS) or resource (XCP) the outstanding seed was given for; None when no
        seed awaits its key (none asked, or already answered)."""
        return self._level if self._seed is not None else None

    def seed(self, level: int) -> bytes | None:
        """A new seed (all zeros when already unlocked, ISO 14229-1); None while delayed."""
        if self.delay_active():
            return None
        if self.unlocked:
            return bytes(SEED_BYTES)
        s = self.random_bytes(SEED_BYTES)
        if not any(s):
            s = b"\x00\x00\x00\x01"          # an all-zero seed means 'unlocked'
        self._seed, self._level = s, level
        return s

    def check_key(self, key: bytes, level: int | None) -> int:
        if self.delay_active():
            return KEY_DELAY
        if self._seed is None or level != self._level:
            return KEY_SEQUENCE
        expected = self.cfg.algorithm(self._seed, level)
        self._seed = None
        if key == expected:
            self.unlocked = True
            self.failed_attempts = 0
            return KEY_OK
        self.wrong_keys += 1
        self.failed_attempts += 1
        if self.failed_attempts >= self.cfg.max_attempts:
            self.failed_attempts = 0
            self.lockouts += 1
            self._locked_until = self.clock() + self.cfg.lockout_s
            return KEY_LOCKED_OUT
        return KEY_INVALID


__all__ = ["SecurityConfig", "SecurityGate", "development_key", "load_security_config",
           "resolve_algorithm", "KEY_OK", "KEY_INVALID", "KEY_LOCKED_OUT", "KEY_SEQUENCE", "KEY_DELAY"]
