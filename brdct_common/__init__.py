"""brdct_common package."""
