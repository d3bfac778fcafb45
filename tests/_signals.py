"""Child processes that a test interrupts with SIGINT must start with SIGINT at its default.

A process started in the background by a non-interactive shell (``cmd &`` in a script, as a CI
wrapper may do) inherits SIGINT *ignored*, and Python keeps an ignored SIGINT ignored: the
test's Ctrl-C would then never reach the child (one fresh-clone run hung for good in
test_recording_writer_process waiting for a child that ignored it). Pass
``preexec_fn=sigint_default`` to subprocess.Popen to give the child a terminal's Ctrl-C.
"""
from __future__ import annotations

import signal


def sigint_default() -> None:
    """Popen preexec_fn: SIGINT back to SIG_DFL in the child (Python then installs its
    KeyboardInterrupt handler at start-up)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
