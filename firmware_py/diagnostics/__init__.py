"""UDS diagnostics (ISO 14229-1) over ISO-TP (ISO 15765-2) on CAN FD: the TCU's diagnostic
server, its DTC memory and SecurityAccess (docs/diagnostics.md)."""
