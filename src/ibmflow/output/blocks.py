"""Records kept in memory and written out in blocks.

A block goes out when it holds ``rows`` records, at the first record ``seconds`` of wall time
after the last write (so a slow run's files stay current for a reader), and whenever ``flush``
is called: before each checkpoint (so a restart finds every record up to its step on disk),
at the end of a run and when a run fails. What a block holds does not depend on when it went
out, so a file is the same however its blocks fell.
"""

from __future__ import annotations

import time
from typing import Callable


class BlockBuffer:
    def __init__(self, write: Callable[[list], None], rows: int, seconds: float):
        self.write = write
        self.rows = rows
        self.seconds = seconds
        self.pending: list = []
        self._last = time.monotonic()

    def add(self, record) -> None:
        self.pending.append(record)
        if len(self.pending) >= self.rows or time.monotonic() - self._last >= self.seconds:
            self.flush()

    def flush(self) -> None:
        if self.pending:
            block, self.pending = self.pending, []
            self.write(block)
        self._last = time.monotonic()
