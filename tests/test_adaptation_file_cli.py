"""A corrupt mu adaptation file given to the firmware process (issue 11, bad input): the
firmware falls back to the calibration, says so in one stderr line and in its event log, and
still starts (it answers UDS and reports the calibration's factors). The rejected bytes are kept
beside the file (``.rejected``): the shut-down writes a valid file over the corrupt one. The unit tests of
``MuAdaptation.load`` (tests/test_mu_adaptation.py) check the validation itself; this checks the
process path ``python -m firmware_py --adaptation-file`` end to end."""
from __future__ import annotations

import json

import pytest

from tools.cli.diag import DIDS, decode_did

from _diag_harness import firmware_with_tester


def _mu_factor(client) -> tuple:
    did = DIDS["mu-factor"][0]
    return tuple(decode_did("mu-factor", client.read_data_by_identifier(did).service_data.values[did]).values())


@pytest.mark.parametrize("content", [b"{not json", json.dumps({"schema": "something else"}).encode()])
def test_a_corrupt_adaptation_file_starts_from_the_calibration_and_says_why(tmp_path, content):
    adaptation = tmp_path / "mu_adaptation.json"
    adaptation.write_bytes(content)
    out = tmp_path / "fw"
    with firmware_with_tester(out, extra=["--adaptation-file", str(adaptation)]) as (client, _):
        assert _mu_factor(client) == (1.0, 1.0)          # the calibration's start, not the file's
    lines = [ln for ln in (out / "firmware.stderr").read_text().splitlines() if "adaptation" in ln]
    assert len(lines) == 1 and "rejected, starting from the calibration" in lines[0], lines
    events = [json.loads(ln) for ln in (out / "firmware_events.jsonl").read_text().splitlines()]
    ev = [e for e in events if e.get("event") == "mu_adaptation_file"]
    assert len(ev) == 1 and ev[0]["status"] == "rejected" and ev[0]["error"], ev
    assert ev[0]["mu_factor"] == [1.0, 1.0]
    kept = tmp_path / "mu_adaptation.json.rejected"
    assert ev[0]["kept_as"] == str(kept) and kept.read_bytes() == content
    saved = json.loads(adaptation.read_text())           # the shut-down's file is valid again
    assert saved["mu_factor"] == [1.0, 1.0]
