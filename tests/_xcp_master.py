"""pyxcp as the independent XCP master over a python-can bus we open (brdct_unix or socketcan).

How pyxcp is driven (its traitlets configuration fights a test: the global application reads
``pyxcp_conf.py`` and sys.argv): ``pyxcp.config.create_application_from_config`` builds the
configuration in code (CAN ids, classic CAN, timeout), and the already-open python-can bus is
handed to ``pyxcp.master.Master(..., transport_layer_interface=bus)``, pyxcp's documented way
to use a user-supplied interface. A ``FrameAcquisitionPolicy`` subclass collects the DAQ
frames (pyxcp's decoded-DAQ recorders need an A2L-less C++ setup we do not need here; the
frames are decoded in the test from the ODT layout it configured).

Every wait here is bounded and fails with a message (a hang must fail a test, never block CI):

- ``DaqCollector.wait_count``: the arrival of the n-th frame of one PID (an event: the feeding
  thread notifies when the count is reached), or the end of the frame source (the bench run
  finished, ``end_of_source``), or a timeout. The count is kept per frame in O(1): the first
  version re-counted every frame received under the lock at every frame (O(n^2) over a run),
  which starved pyxcp's receive thread under load; with the firmware's lockstep XCP bus
  waiting up to 1 s for a full reader queue, the whole bench then ran at that thread's pace.
- ``connect``: CONNECT retried with a short timeout until the slave answers, then the
  request/response pairing is re-established (pyxcp hands out responses in arrival order and
  never drops a late one: the answer to a CONNECT that had timed out would otherwise be taken
  as the answer to the next command, and every later command would read its predecessor's).
"""
from __future__ import annotations

import logging
import threading
import time

from pyxcp.config import create_application_from_config
from pyxcp.master import Master
from pyxcp.transport.base import EmptyFrameError
from pyxcp.transport.transport_ext import FrameAcquisitionPolicy, FrameCategory
from pyxcp.types import Command, XcpTimeoutError

from firmware_py.xcp.slave import CAN_ID_MASTER, CAN_ID_SLAVE

# answer lengths after the PID byte (firmware_py/xcp/slave.py, unpadded classic frames)
_CONNECT_ANSWER_LEN = 7
_GET_STATUS_ANSWER_LEN = 5


class DaqCollector(FrameAcquisitionPolicy):
    """Keeps every DAQ frame's payload and counts the frames per PID (first byte)."""

    def __init__(self):
        super().__init__(filtered_out=None)
        self.frames: list[bytes] = []
        self.pid_counts = [0] * 256
        self.cond = threading.Condition()
        self.source_ended = False
        self._want = None                 # (pid, n) a waiter waits for

    def feed(self, category, counter, timestamp, payload):
        if category == FrameCategory.DAQ:
            frame = bytes(payload)
            pid = frame[0]
            with self.cond:
                self.frames.append(frame)
                self.pid_counts[pid] += 1
                want = self._want
                if want is not None and pid == want[0] and self.pid_counts[pid] >= want[1]:
                    self.cond.notify_all()

    def finalize(self):
        pass

    def end_of_source(self) -> None:
        """No more frames will come (the run that sends them finished): wake the waiter."""
        with self.cond:
            self.source_ended = True
            self.cond.notify_all()

    def wait_count(self, pid: int, n: int, timeout_s: float) -> int:
        """Block until ``n`` frames of ``pid`` have arrived, the source ended or ``timeout_s``
        passed; returns the count then (the caller asserts it)."""
        with self.cond:
            self._want = (pid, n)
            try:
                self.cond.wait_for(lambda: self.pid_counts[pid] >= n or self.source_ended, timeout=timeout_s)
                return self.pid_counts[pid]
            finally:
                self._want = None


def xcp_master(bus, timeout_s: float = 2.0, policy=None, key_function=None) -> Master:
    """``key_function(resource, seed) -> key``: pyxcp's ``seed_n_key_function`` (cond_unlock)."""
    app = create_application_from_config({
        "Transport": {"CAN": {"can_id_master": CAN_ID_MASTER, "can_id_slave": CAN_ID_SLAVE, "fd": False,
                              "max_dlc_required": False},
                      },
    }, log_level=logging.WARNING)
    app.transport.timeout = timeout_s
    # errors are what the tests check: no retries or automatic recovery by pyxcp's error matrix
    app.general.disable_error_handling = True
    if key_function is not None:
        app.general.seed_n_key_function = key_function
    return Master("can", app, policy=policy or DaqCollector(), transport_layer_interface=bus)


def connect(master, deadline_s: float = 300.0, attempt_timeout_s: float = 2.0, alive=None):
    """CONNECT until the slave answers (bounded by ``deadline_s``; ``alive()`` False: the
    slave's process ended, fail at once), then re-pair requests and responses if any CONNECT
    timed out. Returns pyxcp's ConnectResponse."""
    transport = master.transport
    request_timeout_ns = transport.timeout
    transport.timeout = int(attempt_timeout_s * 1e9)
    t_end = time.monotonic() + deadline_s
    timed_out = 0
    try:
        while True:
            try:
                res = master.connect()
                break
            except XcpTimeoutError:
                timed_out += 1
                if alive is not None and not alive():
                    raise AssertionError("the XCP slave's process ended before it answered CONNECT") from None
                if time.monotonic() > t_end:
                    raise AssertionError(f"the XCP slave never answered CONNECT ({timed_out} attempts "
                                         f"in {deadline_s:.0f} s)") from None
    finally:
        transport.timeout = request_timeout_ns
    if timed_out:
        _resynchronise(transport, timed_out)
    return res


def _resynchronise(transport, stale_max: int) -> None:
    """Consume the answers of CONNECTs that timed out but reached the slave.

    The slave answers in request order and the only requests still unanswered are CONNECTs,
    so GET_STATUS is sent until an answer of GET_STATUS's length arrives (the ones before are
    CONNECT answers); k GET_STATUS sent means k - 1 of their answers are still to come, and
    they are taken off the queue one by one (each waits with the request timeout)."""
    sent = 0
    while True:
        answer = transport.request(Command.GET_STATUS)
        sent += 1
        if len(answer) == _GET_STATUS_ANSWER_LEN:
            break
        assert len(answer) == _CONNECT_ANSWER_LEN, f"unexpected XCP answer {bytes(answer).hex()} while re-synchronising"
        assert sent <= stale_max + 1, "more stale CONNECT answers than CONNECTs sent"
    for k in range(sent - 1):
        try:
            transport.get()
        except EmptyFrameError:
            raise AssertionError(f"XCP answer {k + 1} of {sent - 1} to GET_STATUS (re-synchronising) never came") \
                from None


def error_code(exc) -> str:
    """The XCP error name of a pyxcp XcpResponseError (e.g. 'ERR_OUT_OF_RANGE')."""
    return str(exc.get_error_code())
