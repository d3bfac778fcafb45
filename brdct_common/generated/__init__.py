"""Modules generated from the DBC (checked in; tests regenerate and compare)."""
