"""The one error type of the importers: `FormatError("<file>: <problem>")`."""

from __future__ import annotations

from pathlib import Path


class FormatError(ValueError):
    """A file that is missing, truncated, or not in the expected format (one line)."""

    def __init__(self, path: Path | str, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{path}: {problem}")
