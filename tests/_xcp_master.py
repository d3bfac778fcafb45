"""pyxcp as the independent XCP master over a python-can bus we open (brdct_unix or socketcan).

How pyxcp is driven (its traitlets configuration fights a test: the global application reads
``pyxcp_conf.py`` and sys.argv): ``pyxcp.config.create_application_from_config`` builds the
configuration in code (CAN ids, classic CAN, timeout), and the already-open python-can bus is
handed to ``pyxcp.master.Master(..., transport_layer_interface=bus)``, pyxcp's documented way
to use a user-supplied interface. A ``FrameAcquisitionPolicy`` subclass collects the DAQ
frames (pyxcp's decoded-DAQ recorders need an A2L-less C++ setup we do not need here; the
frames are decoded in the test from the ODT layout it configured).
"""
from __future__ import annotations

import logging
import threading

from pyxcp.config import create_application_from_config
from pyxcp.master import Master
from pyxcp.transport.transport_ext import FrameAcquisitionPolicy, FrameCategory

from firmware_py.xcp.slave import CAN_ID_MASTER, CAN_ID_SLAVE


class DaqCollector(FrameAcquisitionPolicy):
    """Keeps every DAQ frame's payload; ``wait(pred)`` blocks on the arrival of frames (event)."""

    def __init__(self):
        super().__init__(filtered_out=None)
        self.frames: list[bytes] = []
        self.cond = threading.Condition()

    def feed(self, category, counter, timestamp, payload):
        if category == FrameCategory.DAQ:
            with self.cond:
                self.frames.append(bytes(payload))
                self.cond.notify_all()

    def finalize(self):
        pass

    def wait(self, pred, timeout_s: float) -> bool:
        with self.cond:
            return self.cond.wait_for(lambda: pred(self.frames), timeout=timeout_s)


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


def connect(master, attempts: int = 60):
    """CONNECT until the slave answers (bounded: attempts x the transport timeout)."""
    from pyxcp.types import XcpTimeoutError
    for _ in range(attempts):
        try:
            return master.connect()
        except XcpTimeoutError:
            continue
    raise RuntimeError("the XCP slave never answered CONNECT")


def error_code(exc) -> str:
    """The XCP error name of a pyxcp XcpResponseError (e.g. 'ERR_OUT_OF_RANGE')."""
    return str(exc.get_error_code())
