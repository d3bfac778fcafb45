"""When a lockstep wait may busy-poll the bus instead of sleeping in the kernel.

In a two-process lockstep run one process computes while the other waits for its frame. A
wait that sleeps in ``select`` pays a wake-up of the sleeping process on every hop (~60 us
each on this VM, measured: a 300 us lockstep tick of which ~130 us were the two wake-ups).
Polling for a short window instead answers within a few microseconds, but only while each
process has a core of its own: on a contended host the poller takes the CPU its peer needs,
and a plain poll under two CPU hogs fell to 0.19x real time (vs 0.8x sleeping).

So the poll watches for that: a gap between two polls longer than ``gap_s`` means the poller
was descheduled (the CPU is contended). Each such preemption doubles the number of following
waits that sleep without polling (1, 3, 7 ... up to ``2**max_level - 1``), and so does a poll
whose window ran out without an answer; every ``recover_after`` waits in a row that the peer
answered within the window halve it again. A quiet host then polls
almost every wait, a loaded one almost never. A host with one usable CPU (the vcan VM) never
polls: the peer cannot run while we poll.

Only the timing changes: which frames are handled, and in which order, is the same either way.
"""
from __future__ import annotations

import os

DEFAULT_WINDOW_S = 0.001
ENV_WINDOW = "BRDCT_LOCKSTEP_SPIN_S"


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask; os.cpu_count() where there is none)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def window_from_env(environ=os.environ) -> float:
    """The poll window [s]: ``$BRDCT_LOCKSTEP_SPIN_S`` (0 turns polling off), else 1 ms.
    Raises ValueError naming the variable for a value that is not a number >= 0."""
    raw = environ.get(ENV_WINDOW)
    if raw is None or raw == "":
        return DEFAULT_WINDOW_S
    try:
        value = float(raw)
    except ValueError:
        raise ValueError(f"{ENV_WINDOW}={raw!r}: not a number of seconds") from None
    if not value >= 0.0 or value == float("inf"):
        raise ValueError(f"{ENV_WINDOW}={raw!r}: must be a finite number of seconds >= 0")
    return value


class SpinPolicy:
    """Poll-or-sleep decision for lockstep waits, with an exponential back-off on preemption.

    :param window_s: longest poll before the wait sleeps in the kernel [s]; 0 never polls.
    :param cpus: usable CPUs; below 2 the policy never polls.
    :param gap_s: a gap between two polls longer than this counts as a preemption [s].
    :param max_level: the back-off doubles up to ``2**max_level - 1`` sleeping waits.
    :param recover_after: answered polls in a row that undo one doubling.
    """

    def __init__(self, window_s: float = DEFAULT_WINDOW_S, cpus: int | None = None,
                 gap_s: float = 100e-6, max_level: int = 10, recover_after: int = 16) -> None:
        if not window_s >= 0.0:
            raise ValueError(f"SpinPolicy: window_s must be >= 0 s, got {window_s!r}")
        if not gap_s > 0.0:
            raise ValueError(f"SpinPolicy: gap_s must be > 0 s, got {gap_s!r}")
        if max_level < 0:
            raise ValueError(f"SpinPolicy: max_level must be >= 0, got {max_level!r}")
        cpus = usable_cpus() if cpus is None else cpus
        self.window_s = float(window_s) if cpus >= 2 else 0.0
        self.gap_s = float(gap_s)
        self.max_level = int(max_level)
        self.recover_after = max(1, int(recover_after))
        self.level = 0            # back-off exponent: 2**level - 1 sleeping waits after a preemption
        self.skip = 0             # sleeping waits left before the next poll
        self.streak = 0           # answered polls since the last back-off
        self.preempted = 0        # polls given up because the CPU was taken away
        self.answered = 0         # waits the peer answered within the poll window
        self.timeouts = 0         # polls that ran out of window without an answer
        self.polls = 0            # waits that polled at all

    def should_poll(self) -> bool:
        """True when this wait polls first; counts down the back-off otherwise."""
        if self.window_s <= 0.0:
            return False
        if self.skip > 0:
            self.skip -= 1
            return False
        self.polls += 1
        return True

    def on_preempted(self) -> None:
        """The poll saw a gap > gap_s: the CPU is contended; sleep the next waits."""
        self.preempted += 1
        self._back_off()

    def _back_off(self) -> None:
        self.streak = 0
        if self.level < self.max_level:
            self.level += 1
        self.skip = (1 << self.level) - 1

    def on_timeout(self) -> None:
        """The window passed without an answer: the peer is slow (a contended CPU, or a long
        tick); polling it costs a core for nothing, so back off as for a preemption."""
        self.timeouts += 1
        self._back_off()

    def on_answered(self) -> None:
        """The peer answered within the poll window, undisturbed: poll more again."""
        self.answered += 1
        self.streak += 1
        if self.streak >= self.recover_after and self.level > 0:
            self.level -= 1
            self.streak = 0

    def summary(self) -> dict:
        """Counts for a run's summary (timing only: they vary from run to run)."""
        return {"window_s": self.window_s, "polls": self.polls, "answered": self.answered,
                "preempted": self.preempted, "timeouts": self.timeouts}
