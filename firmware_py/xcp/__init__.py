"""XCP on CAN (ASAM MCD-1 XCP 1.x) for measurement and calibration, on the second channel:
the registry of measurements and characteristics (registry.py), the slave (slave.py), the A2L
writer (a2l.py). docs/xcp.md."""
