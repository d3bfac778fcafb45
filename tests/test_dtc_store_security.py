"""DTC memory (firmware_py/diagnostics/dtc_store.py) and SecurityAccess state
(firmware_py/diagnostics/security.py) without a bus:

- a latched safety fault gets the ISO 14229-1 status 0xAF, keeps confirmed/pending across a
  power cycle (file round trip) while testFailed and testFailedThisOperationCycle restart;
  a warning is pending, never confirmed; clear gives 0x50;
- a corrupt DTC file (not JSON, bad checksum, unknown DTC, status out of range) is logged with
  the file and field, and the memory starts empty;
- wrong keys are counted, the last allowed one locks out, the delay refuses seeds and keys
  until it expires (a fake clock: no sleeping); configuration errors name file and field.
"""
from __future__ import annotations

import json

import pytest

from brdct_common.paramfile import ParamError
from firmware_py.diagnostics.dtc_store import DtcStore, _checksum, dtc_of
from firmware_py.diagnostics.security import (KEY_DELAY, KEY_INVALID, KEY_LOCKED_OUT, KEY_OK, KEY_SEQUENCE,
                                              SecurityConfig, SecurityGate, development_key,
                                              load_security_config)
from firmware_py.fault_monitor import FAULT_FORCE1, WARN_MU_DEVIATION


def _status(store, code):
    return dict(store.matching(0xFF)).get(dtc_of(code), 0)


def test_latched_fault_status_bits_and_power_cycle(tmp_path):
    path = tmp_path / "dtc.json"
    s = DtcStore(path)
    s.observe(0, 0)                       # first tick: all tests completed
    assert s.matching(0xFF) == []
    s.observe(FAULT_FORCE1, WARN_MU_DEVIATION)
    assert _status(s, FAULT_FORCE1) == 0xAF
    assert _status(s, WARN_MU_DEVIATION) == 0x27      # failed, this cycle, pending, since clear
    s.observe(FAULT_FORCE1, 0)                        # warning gone: testFailed drops
    assert _status(s, WARN_MU_DEVIATION) == 0x26
    s.flush()
    s2 = DtcStore(path)                               # power cycle
    assert _status(s2, FAULT_FORCE1) == 0xEC          # confirmed, pending, since clear, not completed
    s2.observe(0, 0)
    assert _status(s2, FAULT_FORCE1) == 0xAC
    assert dtc_of(FAULT_FORCE1) in dict(s2.matching(0x08))
    assert dtc_of(WARN_MU_DEVIATION) not in dict(s2.matching(0x08))
    s2.clear()
    assert _status(s2, FAULT_FORCE1) == 0x50
    s2.observe(0, 0)
    assert s2.matching(0xFF) == []
    s2.flush()
    assert DtcStore(path).matching(0x08) == []


@pytest.mark.parametrize("mutate, field", [
    (lambda img: "{not json", "Expecting"),
    (lambda img: json.dumps(dict(img, sha256="0" * 64)), "sha256"),
    (lambda img: json.dumps(dict(img, format="other/9")), "format"),
    (lambda img: json.dumps({**img, "dtcs": {"0x999900": {"status": 9}},    # valid checksum
                              "sha256": _checksum({"0x999900": {"status": 9}})}), "0x999900"),
])
def test_corrupt_dtc_file_starts_empty(tmp_path, mutate, field):
    path = tmp_path / "dtc.json"
    s = DtcStore(path)
    s.observe(FAULT_FORCE1, 0)
    s.flush()
    path.write_text(mutate(json.loads(path.read_text())))
    logged = []
    s2 = DtcStore(path, log=logged.append)
    s2.observe(0, 0)
    assert s2.matching(0xFF) == []
    assert len(logged) == 1 and str(path) in logged[0] and field in logged[0]


def test_status_out_of_range_is_refused(tmp_path):
    path = tmp_path / "dtc.json"
    s = DtcStore(path)
    s.observe(FAULT_FORCE1, 0)
    s.flush()
    img = json.loads(path.read_text())
    key = next(iter(img["dtcs"]))
    img["dtcs"][key]["status"] = 300
    img["sha256"] = _checksum(img["dtcs"])            # a valid checksum over a bad value
    path.write_text(json.dumps(img))
    logged = []
    s2 = DtcStore(path, log=logged.append)
    s2.observe(0, 0)
    assert s2.matching(0xFF) == []
    assert "status 300" in logged[0]


class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_wrong_keys_counted_delayed_locked_out():
    clock = FakeClock()
    g = SecurityGate(SecurityConfig(max_attempts=3, lockout_s=10.0), clock=clock,
                     random_bytes=lambda n: b"\x01\x02\x03\x04")
    assert g.check_key(b"\0\0\0\0", 1) == KEY_SEQUENCE
    results = []
    for _ in range(3):
        seed = g.seed(1)
        results.append(g.check_key(bytes(b ^ 0xFF for b in development_key(seed, 1)), 1))
    assert results == [KEY_INVALID, KEY_INVALID, KEY_LOCKED_OUT]
    assert g.wrong_keys == 3 and g.lockouts == 1 and not g.unlocked
    clock.t += 9.9
    assert g.seed(1) is None and g.check_key(b"\0\0\0\0", 1) == KEY_DELAY
    clock.t += 0.2                                    # the delay has expired
    seed = g.seed(1)
    assert g.check_key(development_key(seed, 1), 1) == KEY_OK and g.unlocked
    assert g.seed(1) == b"\0\0\0\0"                   # unlocked: the all-zero seed


def test_pending_level_names_the_outstanding_seed():
    """The public query XCP's UNLOCK uses (it names no resource): the level of the seed that
    awaits its key, None before any seed and once the key was checked, right or wrong."""
    g = SecurityGate(SecurityConfig(max_attempts=3, lockout_s=10.0), clock=FakeClock(),
                     random_bytes=lambda n: b"\x01\x02\x03\x04")
    assert g.pending_level is None
    seed = g.seed(2)
    assert g.pending_level == 2
    assert g.check_key(development_key(seed, 1), 1) == KEY_SEQUENCE and g.pending_level == 2  # other level
    assert g.check_key(b"\0\0\0\0", 2) == KEY_INVALID and g.pending_level is None
    seed = g.seed(1)
    assert g.check_key(development_key(seed, g.pending_level), g.pending_level) == KEY_OK
    assert g.pending_level is None and g.unlocked


def test_development_key_documented_value():
    # docs/diagnostics.md: key[i] = ((seed[i] XOR "BRDC"[i]) + level) mod 256
    assert development_key(bytes.fromhex("00ff1020"), 1) == bytes.fromhex("43ae5564")


@pytest.mark.parametrize("text, field", [
    ('algorithm = "nosuchmodule_xyz:key"\n', "algorithm"),
    ('algorithm = "json"\n', "algorithm"),
    ("max_attempts = 0\n", "max_attempts"),
    ("lockout_s = -1\n", "lockout_s"),
    ("colour = 1\n", "colour"),
])
def test_security_config_errors_name_file_and_field(tmp_path, text, field):
    p = tmp_path / "sec.toml"
    p.write_text(text)
    with pytest.raises(ParamError, match=field) as exc:
        load_security_config(p)
    assert str(p) in str(exc.value)
