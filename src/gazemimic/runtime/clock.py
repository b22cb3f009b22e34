"""The loop's clock: what `RobotLoop` reads for its deadlines, its log's `wall` and its status file.

`SystemClock` is the robot's (monotonic deadlines, wall time for the records). `ManualClock` is a clock
that moves only when it is told to or when the loop waits on it, so that a test drives the loop's time
step by step without sleeping: a slow step, a stall and a silence are then counted in the loop's own
steps, on any machine under any load.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol


class Clock(Protocol):
    def monotonic(self) -> float:
        """Seconds on a clock that never goes back (the deadlines)."""
        ...

    def wall(self) -> float:
        """Seconds since the epoch (the log's `wall`, the status file's `wall_time`)."""
        ...

    def wait(self, stop: threading.Event, seconds: float) -> bool:
        """Wait up to `seconds`, or until `stop` is set: True when it was set."""
        ...


class SystemClock:
    def monotonic(self) -> float:
        return time.monotonic()

    def wall(self) -> float:
        return time.time()

    def wait(self, stop: threading.Event, seconds: float) -> bool:
        return stop.wait(seconds)


class ManualClock:
    """A clock whose time is a number: `advance` moves it (a step that takes long), and a wait moves it
    to the end of the wait at once (the loop's pacing, which takes no real time)."""

    def __init__(self, start: float = 0.0, epoch: float = 1.7e9):
        self.now = float(start)
        self._epoch = float(epoch) - float(start)

    def advance(self, seconds: float) -> None:
        if not seconds >= 0:
            raise ValueError(f"a clock does not go back: advance({seconds!r})")
        self.now += seconds

    def monotonic(self) -> float:
        return self.now

    def wall(self) -> float:
        return self._epoch + self.now

    def wait(self, stop: threading.Event, seconds: float) -> bool:
        if stop.is_set():
            return True
        self.advance(max(0.0, seconds))
        return stop.is_set()
