"""``brdct diag SUBCOMMAND``: a small UDS tester (udsoncan + can-isotp) for the TCU's diagnostic
server (firmware_py/diagnostics, docs/diagnostics.md).

  brdct diag dtc [--mask 0x08]      DTCs whose status matches the mask (default: all, 0xFF)
  brdct diag clear                  ClearDiagnosticInformation (extended session, SecurityAccess)
  brdct diag read DID               ReadDataByIdentifier, DID by number (0xF195) or name (version)
  brdct diag reset                  ECUReset softReset (extended session, SecurityAccess)

The bus is ``--bus``/``--channel`` as for ``brdct firmware``; the key algorithm is the one the
firmware uses (``--security FILE`` or $BRDCT_SECURITY_CONFIG, else the development key).
"""
from __future__ import annotations

import argparse
import struct
import sys

# DIDs of the server (firmware_py/diagnostics/uds_server.py) with their layouts
DIDS = {
    "version": (0xF195, "ascii"),
    "calibration-hash": (0xF1A0, "hex"),
    "touch-points": (0xF1B0, ">ff"),
    "mu": (0xF1B1, ">ff"),
    "mu-factor": (0xF1B2, ">ff"),
    "phase": (0xF1C0, ">B"),
    "gear": (0xF1C1, ">BB"),
    "deadline": (0xF1D0, ">IIII"),
    "diag-link": (0xF1D1, ">IIII"),
}
DID_FIELDS = {"touch-points": ("q_touch1_rad", "q_touch2_rad"), "mu": ("mu1", "mu2"),
              "mu-factor": ("mu_factor1", "mu_factor2"), "phase": ("phase",),
              "gear": ("gear", "target_gear"),
              "deadline": ("ticks", "overruns", "compute_max_us", "lateness_max_us"),
              "diag-link": ("rx_frames", "rx_dropped", "tx_frames", "isotp_errors")}
REQUEST_ID, RESPONSE_ID = 0x7E0, 0x7E8


def _raw_codec():
    import udsoncan

    class RawCodec(udsoncan.DidCodec):
        """The DID's bytes as they are (the tester decodes them by its table)."""

        def encode(self, value):
            return bytes(value)

        def decode(self, payload):
            return bytes(payload)

        def __len__(self):
            raise udsoncan.DidCodec.ReadAllRemainingData

    return RawCodec()


def uds_client(bus, *, security_file=None, request_timeout_s: float = 5.0, request_id=REQUEST_ID,
               response_id=RESPONSE_ID):
    """A udsoncan Client over can-isotp on ``bus`` (open it with ``with``)."""
    import isotp
    import udsoncan.configs
    from udsoncan.client import Client
    from udsoncan.connections import PythonIsoTpConnection

    from firmware_py.diagnostics.isotp_link import isotp_params
    from firmware_py.diagnostics.security import load_security_config

    sec = load_security_config(security_file)
    address = isotp.Address(isotp.AddressingMode.Normal_11bits, txid=request_id, rxid=response_id)
    # the tester asks for no gap (its reader thread keeps up); the TCU paces its own frames
    stack = isotp.CanStack(bus, address=address, params=isotp_params(stmin_ms=0, blocksize=0, tx_stmin_s=None))
    config = dict(udsoncan.configs.default_client_config)
    codec = _raw_codec()
    config["data_identifiers"] = {did: codec for did, _ in DIDS.values()}
    config["security_algo"] = lambda level, seed, params: sec.algorithm(bytes(seed), (level + 1) // 2)
    config["request_timeout"] = request_timeout_s
    config["p2_timeout"] = max(1.0, request_timeout_s / 2)
    config["p2_star_timeout"] = request_timeout_s
    config["use_server_timing"] = False    # a loaded bench host answers later than the P2 it announces
    return Client(PythonIsoTpConnection(stack), config=config)


def decode_did(name: str, raw: bytes):
    kind = DIDS[name][1]
    if kind == "ascii":
        return raw.decode("ascii", "replace")
    if kind == "hex":
        return raw.hex()
    return dict(zip(DID_FIELDS[name], struct.unpack(kind, raw)))


def _did_name(text: str) -> str:
    if text in DIDS:
        return text
    try:
        number = int(text, 0)
    except ValueError:
        number = None
    for name, (did, _) in DIDS.items():
        if did == number:
            return name
    raise ValueError(f"DID {text!r} unknown; known: " + ", ".join(f"{n} (0x{d:04X})" for n, (d, _) in DIDS.items()))


def unlock(client) -> None:
    from udsoncan.services import DiagnosticSessionControl
    client.change_session(DiagnosticSessionControl.Session.extendedDiagnosticSession)
    client.unlock_security_access(1)


def build_parser() -> argparse.ArgumentParser:
    from brdct_common.transport import BUS_KINDS
    ap = argparse.ArgumentParser(prog="brdct diag", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bus", default="auto", choices=BUS_KINDS)
    ap.add_argument("--channel", default=None)
    ap.add_argument("--security", default=None, help="key algorithm configuration (TOML)")
    ap.add_argument("--timeout", type=float, default=5.0, help="request timeout [s]")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("dtc", help="read DTCs by status mask")
    p.add_argument("--mask", default="0xFF", help="DTC status mask (default 0xFF: any bit)")
    sub.add_parser("clear", help="clear all DTCs")
    p = sub.add_parser("read", help="read a data identifier")
    p.add_argument("did", help="number (0xF195) or name: " + ", ".join(DIDS))
    sub.add_parser("reset", help="soft reset (NEUTRAL or FAULT_SAFE only)")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        mask = int(getattr(args, "mask", "0xFF"), 0)
        if not 0 <= mask <= 0xFF:
            raise ValueError
    except ValueError:
        print(f"brdct diag: --mask {args.mask!r} is not a status byte 0..0xFF", file=sys.stderr)
        return 2
    try:
        name = _did_name(args.did) if args.cmd == "read" else None
    except ValueError as exc:
        print(f"brdct diag: {exc}", file=sys.stderr)
        return 2
    import udsoncan.exceptions as ux
    from brdct_common.paramfile import ParamError
    from brdct_common.transport import BusOpenError, open_bus
    from firmware_py.diagnostics.dtc_store import dtc_text
    try:
        bus = open_bus(args.bus, args.channel)
    except BusOpenError as exc:
        print(f"brdct diag: {exc}", file=sys.stderr)
        return 3
    try:
        with uds_client(bus, security_file=args.security, request_timeout_s=args.timeout) as client:
            if args.cmd == "dtc":
                resp = client.get_dtc_by_status_mask(mask)
                dtcs = resp.service_data.dtcs
                for d in dtcs:
                    print(f"{dtc_text(d.id)}  0x{d.id:06X}  status 0x{d.status.get_byte_as_int():02X}")
                print(f"{len(dtcs)} DTC(s) match status mask 0x{mask:02X}")
            elif args.cmd == "clear":
                unlock(client)
                client.clear_dtc(0xFFFFFF)
                print("DTCs cleared")
            elif args.cmd == "read":
                did = DIDS[name][0]
                resp = client.read_data_by_identifier(did)
                print(f"{name} (0x{did:04X}): {decode_did(name, resp.service_data.values[did])}")
            elif args.cmd == "reset":
                unlock(client)
                client.ecu_reset(3)
                print("soft reset accepted")
    except ParamError as exc:
        print(f"brdct diag: {exc}", file=sys.stderr)
        return 2
    except ux.NegativeResponseException as exc:
        r = exc.response
        print(f"brdct diag: negative response 0x{r.code:02X} ({r.code_name}) to service {r.service.get_name()}",
              file=sys.stderr)
        return 1
    except ux.TimeoutException as exc:
        print(f"brdct diag: no answer from the TCU ({exc})", file=sys.stderr)
        return 1
    finally:
        bus.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
