"""A progress bar over task runs with per-task counts and an ETA (tqdm)."""

from __future__ import annotations

import sys
from collections import Counter


class Progress:
    def __init__(self, totals: Counter, enabled: bool | None = None) -> None:
        self.totals = totals
        self.done: Counter = Counter()
        if enabled is None:
            enabled = sys.stderr.isatty()
        self._bar = None
        if enabled:
            from tqdm import tqdm

            self._bar = tqdm(total=sum(totals.values()), unit="task", dynamic_ncols=True,
                             mininterval=0.2, file=sys.stderr, leave=True)

    def advance(self, task: str) -> None:
        self.done[task] += 1
        if self._bar is not None:
            self._bar.update(1)
            self._bar.set_postfix_str(self._counts(), refresh=False)

    def _counts(self) -> str:
        parts = [f"{t} {self.done[t]}/{n}" for t, n in self.totals.items() if self.done[t] < n]
        return " · ".join(parts[:4]) if parts else "all done"

    def close(self) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(self._counts())
            self._bar.close()
