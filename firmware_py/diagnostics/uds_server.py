"""The TCU's UDS server (ISO 14229-1) on its ISO-TP link: sessions, ECUReset, ReadDataByIdentifier,
ReadDTCInformation, ClearDiagnosticInformation, TesterPresent, SecurityAccess.

The server is ours and not udsoncan's: udsoncan is a client (tester) library and has no
server; the tests and ``brdct diag`` use udsoncan as the independent client against this code.

Where the work runs (docs/diagnostics.md):
- per tick, :meth:`UdsServer.tick` (allocation-free): the DTC status update from the fault
  monitor and at most one diagnostic frame sent (IsoTpLink.send_budgeted);
- idle work (``CanNode.idle_work``, after the tick in real time, while waiting for the plant in
  lockstep): the ISO-TP state machine, request decoding and the response, the DTC file write,
  the soft reset. This part allocates (bytes, lists); it is never inside the tick.
"""
from __future__ import annotations

import struct
import sys
import time
from importlib import metadata

from ..phases import Phase
from .dtc_store import AVAILABILITY_MASK, DtcStore
from .isotp_link import IsoTpLink
from .security import (KEY_DELAY, KEY_INVALID, KEY_LOCKED_OUT, KEY_OK, KEY_SEQUENCE, SecurityConfig,
                       SecurityGate)

REQUEST_MESSAGE = "UDS_REQ_TCU"      # DBC names of the physical request / response frames
RESPONSE_MESSAGE = "UDS_RESP_TCU"

# services
SID_DSC, SID_RESET, SID_CLEAR, SID_RDTCI, SID_RDBI, SID_SA, SID_TP = 0x10, 0x11, 0x14, 0x19, 0x22, 0x27, 0x3E
SESSION_DEFAULT, SESSION_EXTENDED = 0x01, 0x03
RESET_SOFT = 0x03
SECURITY_LEVEL = 0x01                 # requestSeed 0x01 / sendKey 0x02
# negative response codes (ISO 14229-1 A.1)
NRC_SERVICE_NOT_SUPPORTED = 0x11
NRC_SUBFUNCTION_NOT_SUPPORTED = 0x12
NRC_INCORRECT_LENGTH = 0x13
NRC_CONDITIONS_NOT_CORRECT = 0x22
NRC_REQUEST_SEQUENCE_ERROR = 0x24
NRC_REQUEST_OUT_OF_RANGE = 0x31
NRC_SECURITY_ACCESS_DENIED = 0x33
NRC_INVALID_KEY = 0x35
NRC_EXCEEDED_ATTEMPTS = 0x36
NRC_DELAY_NOT_EXPIRED = 0x37
NRC_SERVICE_NOT_IN_SESSION = 0x7F

P2_MS = 100                           # server response time announced in 0x50 (10 ms frame pacing + load)
P2_STAR_MS = 5000
S3_S = 5.0                            # non-default session ends this long after the last request

# data identifiers (docs/diagnostics.md)
DID_SOFTWARE_VERSION = 0xF195
DID_CALIBRATION_HASH = 0xF1A0
DID_TOUCH_POINTS = 0xF1B0
DID_MU = 0xF1B1
DID_MU_FACTOR = 0xF1B2
DID_PHASE = 0xF1C0
DID_GEAR = 0xF1C1
DID_DEADLINE = 0xF1D0
DID_DIAG_LINK = 0xF1D1
RESET_PHASES = (int(Phase.NEUTRAL), int(Phase.FAULT_SAFE))


def software_version() -> str:
    try:
        version = metadata.version("brdct")
    except metadata.PackageNotFoundError:
        version = "unknown"
    from brdct_common.provenance import git_state
    commit = git_state().get("commit") or "nogit"
    return f"brdct {version} {commit[:12]}"


class UdsServer:
    """UDS server of one TcuProcess (``proc``: app, node, monitor, cfg.config_files, events)."""

    def __init__(self, proc, dtc: DtcStore, security: SecurityConfig | None = None, clock=time.monotonic):
        self.proc = proc
        node = proc.node
        cb = node.codebook
        self.link = IsoTpLink(node, cb[REQUEST_MESSAGE].frame_id, cb[RESPONSE_MESSAGE].frame_id)
        self.dtc = dtc
        self.security = SecurityGate(security or SecurityConfig(), clock=clock)
        self.clock = clock
        self.session = SESSION_DEFAULT
        self._last_request = 0.0
        self.reset_pending = False
        self.resets = 0
        self.requests = 0
        self.negative = 0
        self._faults = proc.app.supervision.faults
        self._version = software_version().encode()
        cal = proc.cfg.config_files.get("calibration", {}).get("sha256", "")
        self._cal_hash = bytes.fromhex(cal) if cal else bytes(32)
        node.rx_taps[self.link.rx_id] = self.link.on_frame
        node.idle_work.append(self.service)

    # ------------------------------------------------------------------ per tick (no allocation)
    def tick(self) -> None:
        f = self._faults
        self.dtc.observe(f.latched, f.warning)
        self.link.send_budgeted()

    # ------------------------------------------------------------------ idle work
    def service(self) -> None:
        if self.reset_pending and self.link.idle():
            self._soft_reset()
        if self.session != SESSION_DEFAULT and self.clock() - self._last_request > S3_S:
            self._to_default_session()
        if self.link.pending:
            request = self.link.service()
            if request:
                self._last_request = self.clock()
                self.requests += 1
                response = self.handle(request)
                if response is not None:
                    if response[0] == 0x7F:
                        self.negative += 1
                    self.link.send(response)
        self.dtc.flush()

    def close(self) -> None:
        self.dtc.flush()

    def summary(self) -> dict:
        s = self.security
        return {"requests": self.requests, "negative_responses": self.negative, "soft_resets": self.resets,
                "wrong_keys": s.wrong_keys, "lockouts": s.lockouts,
                "isotp": {"rx_frames": self.link.rx_frames, "rx_dropped": self.link.rx_dropped,
                          "tx_frames": self.link.tx_frames, "tx_dropped": self.link.tx_dropped,
                          "errors": self.link.errors, "last_error": self.link.last_error},
                "dtc_file": str(self.dtc.path) if self.dtc.path else None,
                "dtc_load_error": self.dtc.load_error}

    def _to_default_session(self) -> None:
        self.session = SESSION_DEFAULT
        self.security.lock()

    def _soft_reset(self) -> None:
        """ECUReset softReset: the application's state re-initialised from the loaded
        calibration and strategy, keeping the mu factors learned so far (as a shut-down saves
        and the next start-up loads them; the touch-point estimates are not persisted, they
        start over as after a power cycle); the XCP calibration page back to the loaded
        calibration (what the rebuilt application runs on); a new DTC operation cycle;
        default session, locked."""
        self.reset_pending = False
        proc = self.proc
        learned = proc.app.control.mu_adapt.document()
        proc.app.soft_reset()
        proc.app.control.mu_adapt.load_document(learned, "learned before the soft reset")
        if getattr(proc, "xcp", None) is not None:
            proc.xcp.reload_page()
        self._faults = proc.app.supervision.faults
        self.dtc.start_operation_cycle()
        self._to_default_session()
        self.resets += 1
        st = proc.app.state
        proc.events.append({"t": round(st.t, 5), "tick": st.ticks, "event": "uds_soft_reset"})

    # ------------------------------------------------------------------ request decoding
    def handle(self, req: bytes) -> bytes | None:
        """The response to one request (None: suppressed positive response)."""
        sid = req[0]
        fn = self._services.get(sid)
        if fn is None:
            return _nrc(sid, NRC_SERVICE_NOT_SUPPORTED)
        return fn(self, req)

    def _dsc(self, req: bytes):
        if len(req) != 2:
            return _nrc(SID_DSC, NRC_INCORRECT_LENGTH)
        sub = req[1] & 0x7F
        if sub not in (SESSION_DEFAULT, SESSION_EXTENDED):
            return _nrc(SID_DSC, NRC_SUBFUNCTION_NOT_SUPPORTED)
        if sub == SESSION_DEFAULT:
            self._to_default_session()
        else:
            self.session = SESSION_EXTENDED
        if req[1] & 0x80:
            return None
        return bytes((0x50, sub)) + struct.pack(">HH", P2_MS, P2_STAR_MS // 10)

    def _reset(self, req: bytes):
        if len(req) != 2:
            return _nrc(SID_RESET, NRC_INCORRECT_LENGTH)
        sub = req[1] & 0x7F
        if sub != RESET_SOFT:
            return _nrc(SID_RESET, NRC_SUBFUNCTION_NOT_SUPPORTED)
        if not self.security.unlocked:
            return _nrc(SID_RESET, NRC_SECURITY_ACCESS_DENIED)
        if self.proc.app.state.pout.phase not in RESET_PHASES:
            return _nrc(SID_RESET, NRC_CONDITIONS_NOT_CORRECT)
        self.reset_pending = True          # after the response has left (service())
        return None if req[1] & 0x80 else bytes((0x51, sub))

    def _clear(self, req: bytes):
        if len(req) != 4:
            return _nrc(SID_CLEAR, NRC_INCORRECT_LENGTH)
        if req[1:4] != b"\xff\xff\xff":
            return _nrc(SID_CLEAR, NRC_REQUEST_OUT_OF_RANGE)     # only 'all groups'
        if not self.security.unlocked:
            return _nrc(SID_CLEAR, NRC_SECURITY_ACCESS_DENIED)
        self.dtc.clear()
        return b"\x54"

    def _rdtci(self, req: bytes):
        if len(req) < 2:
            return _nrc(SID_RDTCI, NRC_INCORRECT_LENGTH)
        sub = req[1] & 0x7F
        if sub not in (0x01, 0x02):
            return _nrc(SID_RDTCI, NRC_SUBFUNCTION_NOT_SUPPORTED)
        if len(req) != 3:
            return _nrc(SID_RDTCI, NRC_INCORRECT_LENGTH)
        found = self.dtc.matching(req[2] & AVAILABILITY_MASK)
        if sub == 0x01:     # reportNumberOfDTCByStatusMask; format 0x01 = ISO 14229-1 DTC format
            return bytes((0x59, 0x01, AVAILABILITY_MASK, 0x01)) + struct.pack(">H", len(found))
        out = bytearray((0x59, 0x02, AVAILABILITY_MASK))
        for dtc, status in found:
            out += dtc.to_bytes(3, "big") + bytes((status,))
        return bytes(out)

    def _rdbi(self, req: bytes):
        if len(req) < 3 or len(req) % 2 != 1 or len(req) > 17:
            return _nrc(SID_RDBI, NRC_INCORRECT_LENGTH)
        out = bytearray(b"\x62")
        for i in range(1, len(req), 2):
            did = (req[i] << 8) | req[i + 1]
            data = self._did(did)
            if data is None:
                return _nrc(SID_RDBI, NRC_REQUEST_OUT_OF_RANGE)
            out += req[i:i + 2] + data
        return bytes(out)

    def _did(self, did: int) -> bytes | None:
        app = self.proc.app
        st = app.state
        if did == DID_SOFTWARE_VERSION:
            return self._version
        if did == DID_CALIBRATION_HASH:
            return self._cal_hash
        if did == DID_TOUCH_POINTS:       # touch-point estimates q_touch of clutch 1, 2 [rad]
            est = app.supervision.tpa.est
            return struct.pack(">ff", est[0].estimate, est[1].estimate)
        if did == DID_MU:                 # eq 14 friction coefficient estimates [1]
            return struct.pack(">ff", st.mu1, st.mu2)
        if did == DID_MU_FACTOR:          # learned mu_true / mu_model of clutch 1, 2 (mu adaptation) [1]
            ad = app.control.mu_adapt
            return struct.pack(">ff", ad.k1, ad.k2)
        if did == DID_PHASE:
            return bytes((st.pout.phase,))
        if did == DID_GEAR:
            return bytes((st.pout.gear, st.pout.target_gear))
        if did == DID_DEADLINE:           # ticks, overruns, max compute [us], max lateness [us]
            return struct.pack(">IIII", st.ticks & 0xFFFFFFFF, st.overruns & 0xFFFFFFFF,
                               min(int(st.compute_max_s * 1e6), 0xFFFFFFFF),
                               min(int(st.lateness_max_s * 1e6), 0xFFFFFFFF))
        if did == DID_DIAG_LINK:          # ISO-TP frames received, dropped, sent, protocol errors
            k = self.link
            return struct.pack(">IIII", k.rx_frames, k.rx_dropped, k.tx_frames, k.errors)
        return None

    def _sa(self, req: bytes):
        if self.session != SESSION_EXTENDED:
            return _nrc(SID_SA, NRC_SERVICE_NOT_IN_SESSION)
        if len(req) < 2:
            return _nrc(SID_SA, NRC_INCORRECT_LENGTH)
        sub = req[1] & 0x7F
        if sub == SECURITY_LEVEL:
            if len(req) != 2:
                return _nrc(SID_SA, NRC_INCORRECT_LENGTH)
            seed = self.security.seed(SECURITY_LEVEL)
            if seed is None:
                return _nrc(SID_SA, NRC_DELAY_NOT_EXPIRED)
            return bytes((0x67, sub)) + seed
        if sub == SECURITY_LEVEL + 1:
            if len(req) != 6:
                return _nrc(SID_SA, NRC_INCORRECT_LENGTH)
            rc = self.security.check_key(bytes(req[2:]), SECURITY_LEVEL)
            nrc = {KEY_INVALID: NRC_INVALID_KEY, KEY_LOCKED_OUT: NRC_EXCEEDED_ATTEMPTS,
                   KEY_SEQUENCE: NRC_REQUEST_SEQUENCE_ERROR, KEY_DELAY: NRC_DELAY_NOT_EXPIRED}.get(rc)
            if rc != KEY_OK:
                return _nrc(SID_SA, nrc)
            return bytes((0x67, sub))
        return _nrc(SID_SA, NRC_SUBFUNCTION_NOT_SUPPORTED)

    def _tp(self, req: bytes):
        if len(req) != 2:
            return _nrc(SID_TP, NRC_INCORRECT_LENGTH)
        if req[1] & 0x7F != 0:
            return _nrc(SID_TP, NRC_SUBFUNCTION_NOT_SUPPORTED)
        return None if req[1] & 0x80 else b"\x7e\x00"

    _services = {SID_DSC: _dsc, SID_RESET: _reset, SID_CLEAR: _clear, SID_RDTCI: _rdtci,
                 SID_RDBI: _rdbi, SID_SA: _sa, SID_TP: _tp}


def _nrc(sid: int, code: int) -> bytes:
    return bytes((0x7F, sid, code))


def attach_diagnostics(proc, dtc_file=None, security_file=None) -> UdsServer:
    """Start-up: build the DTC store and security configuration and attach the server to the
    process (its tick hook ``proc.diagnostics``, the node's rx tap and idle work)."""
    from .security import load_security_config
    cfg = load_security_config(security_file)
    server = UdsServer(proc, DtcStore(dtc_file), cfg)
    proc.diagnostics = server
    if cfg.source:
        print(f"brdct firmware: security: key algorithm {cfg.algorithm_name} from {cfg.source}", file=sys.stderr)
    return server


__all__ = ["UdsServer", "attach_diagnostics", "REQUEST_MESSAGE", "RESPONSE_MESSAGE"]
