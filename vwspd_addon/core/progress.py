"""Progress on the terminal: one line per stage, redrawn in place on a tty,
throttled to a few updates a second elsewhere."""
from __future__ import annotations

import sys
import time


class TerminalProgress:
    def __init__(self, stream=None, interval: float = 0.5):
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.interval = interval
        self.stage, self.last, self.start = None, 0.0, time.perf_counter()

    def __call__(self, stage: str, fraction: float) -> None:
        now = time.perf_counter()
        if stage != self.stage:
            if self.stage is not None and self.tty:
                self.stream.write("\n")
            self.stage, self.start, self.last = stage, now, 0.0
        elif fraction < 1.0 and now - self.last < self.interval:
            return
        self.last = now
        line = f"[vwspd] {stage:<14} {100 * fraction:5.1f}%  {now - self.start:6.1f} s"
        self.stream.write(("\r" + line) if self.tty else line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.stage is not None and self.tty:
            self.stream.write("\n")
            self.stream.flush()
        self.stage = None
