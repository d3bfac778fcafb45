"""Build steps beyond pip install: the opt-in mypyc build of the tick (compiled.py)."""
