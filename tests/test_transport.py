"""Behaviour of the bus factory (brdct_common.transport)."""

from __future__ import annotations

import shutil
import tempfile

import can
import pytest

from brdct_common.transport import BusOpenError, describe_bus, open_bus, vcan_available
from brdct_common.unix_bus import UnixSocketBus


@pytest.fixture()
def socket_dir(monkeypatch):
    path = tempfile.mkdtemp(prefix="bcan")
    monkeypatch.setenv("BRDCT_CAN_SOCKET_DIR", path)
    yield path
    shutil.rmtree(path, ignore_errors=True)


def test_auto_falls_back_to_brdct_unix_without_socketcan_interface(socket_dir):
    """'auto' with a channel that has no /sys/class/net entry opens brdct_unix on that channel
    (FD enabled); with no channel it picks vcan0 if present, else brdct_unix channel brdct0."""
    bus = open_bus("auto", channel="nosuchcan7")
    try:
        assert isinstance(bus, UnixSocketBus)
        assert bus.channel == "nosuchcan7"
        assert bus.protocol == can.CanProtocol.CAN_FD
    finally:
        bus.shutdown()
    bus = open_bus("auto")
    try:
        if vcan_available("vcan0"):
            assert type(bus).__name__ == "SocketcanBus"
        else:
            assert isinstance(bus, UnixSocketBus) and bus.channel == "brdct0"
    finally:
        bus.shutdown()


def test_auto_buses_meet_across_instances(socket_dir):
    """Two buses opened by open_bus('auto') with the same channel exchange an FD frame."""
    a, b = open_bus("auto", channel="meet0"), open_bus("auto", channel="meet0")
    try:
        a.send(can.Message(arbitration_id=0x110, data=bytes(range(48)), is_fd=True, is_extended_id=False))
        msg = b.recv(1.0)
        assert msg is not None and msg.is_fd and bytes(msg.data) == bytes(range(48))
    finally:
        a.shutdown()
        b.shutdown()


def test_socketcan_on_missing_interface_is_one_line_error():
    """socketcan on an interface that does not exist raises BusOpenError naming interface,
    channel and the OS error, on one line."""
    with pytest.raises(BusOpenError) as info:
        open_bus("socketcan", channel="nosuchcan7")
    text = str(info.value)
    assert "interface=socketcan" in text and "channel=nosuchcan7" in text
    assert "Errno" in text or "does not exist" in text
    assert "\n" not in text
    assert info.value.interface == "socketcan" and info.value.channel == "nosuchcan7"


def test_brdct_unix_unusable_directory_is_bus_open_error(tmp_path):
    """A socket directory that cannot be created is reported as BusOpenError with the OS error."""
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(BusOpenError, match=r"interface=brdct_unix channel=c0: .*Errno"):
        open_bus("brdct_unix", channel="c0", socket_dir=str(blocker))


def test_virtual_bus_is_fd_and_excludes_own_messages():
    """'virtual' opens python-can's in-process bus with FD protocol; the sender does not get
    its own frame, another instance on the channel does."""
    a, b = open_bus("virtual", channel="t_virtual_1"), open_bus("virtual", channel="t_virtual_1")
    try:
        assert a.protocol == can.CanProtocol.CAN_FD
        a.send(can.Message(arbitration_id=0x10, data=bytes(16), is_fd=True, is_extended_id=False))
        assert b.recv(0.5) is not None
        assert a.recv(0.05) is None
        assert "CAN_FD" in describe_bus(a) and "VirtualBus" in describe_bus(a)
    finally:
        a.shutdown()
        b.shutdown()


def test_unknown_kind_and_udp_multicast_are_refused():
    """Only the four kinds are accepted; udp_multicast (leaves the host) is not one of them."""
    with pytest.raises(ValueError, match="udp_multicast"):
        open_bus("udp_multicast")
    with pytest.raises(ValueError, match="expected one of auto, socketcan, virtual, brdct_unix"):
        open_bus("pcan")


def test_vcan_available_rejects_path_tricks():
    """vcan_available only looks up plain interface names in /sys/class/net."""
    assert vcan_available("lo") is True
    assert vcan_available("../lo") is False
    assert vcan_available("nosuchcan7") is False
