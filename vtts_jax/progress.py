"""A minimal progress line on stderr for long runs (no extra dependency)."""

from __future__ import annotations

import sys
import time


class Progress:
    """Print ``label: k/n (p%) elapsed, eta`` on one updating stderr line.

    Disabled when ``enabled`` is False (tests, batch use).
    """

    def __init__(self, total: int, label: str = "", enabled: bool = True):
        self.total = max(int(total), 1)
        self.label = label
        self.enabled = enabled
        self.start = time.perf_counter()
        self.done = 0

    def update(self, n: int = 1) -> None:
        self.done = min(self.done + n, self.total)
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        pct = 100.0 * self.done / self.total
        sys.stderr.write(
            f"\r{self.label}: {self.done}/{self.total} ({pct:5.1f}%) "
            f"elapsed {elapsed:7.1f} s, eta {eta:7.1f} s"
        )
        if self.done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()
