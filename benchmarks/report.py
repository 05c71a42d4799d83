"""Writing a benchmark's result: one JSON file under results/bench/, also printed."""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path
from typing import Any


def write_result(path: str | Path, result: dict[str, Any]) -> None:
    """Add when and where it was measured, write `path` (JSON) and print it."""
    result = {**result, "machine": {**result.get("machine", {}), "python": platform.python_version(),
                                    "platform": platform.platform()},
              "measured_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
