"""A plain text progress bar on stderr (a redrawn line on a terminal, a few lines otherwise)."""

from __future__ import annotations

import sys
import time


class Progress:
    """``update(done)`` as work advances, ``close()`` at the end; cheap enough for a step loop."""

    def __init__(self, total: int, label: str = "", enabled: bool = True, stream=None) -> None:
        self.total = max(int(total), 1)
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self._next = 0
        self._every = max(self.total // (100 if self.tty else 10), 1)
        self._start = time.perf_counter()
        self._closed = False
        self._drawn = -1

    def update(self, done: int) -> None:
        """Redraw at every 1/100 (terminal) or 1/10 of the total, and always at the total: a finished
        bar ends at 100 %."""
        if not self.enabled or done == self._drawn or (done < self._next and done < self.total):
            return
        self._next = done + self._every
        self._drawn = done
        fraction = done / self.total
        elapsed = time.perf_counter() - self._start
        bar = "#" * int(30 * fraction)
        line = f"{self.label} [{bar:<30}] {100 * fraction:5.1f}%  {elapsed:6.1f} s"
        if self.tty:
            self.stream.write("\r" + line)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self._closed or not self.enabled:
            return
        self._closed = True
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
