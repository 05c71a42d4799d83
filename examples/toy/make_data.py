"""Write the toy dataset: one text file per sequence holding a number."""

import sys
from pathlib import Path

root = Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).parent / "data")
n = int(sys.argv[2]) if len(sys.argv) > 2 else 20
root.mkdir(parents=True, exist_ok=True)
for i in range(n):
    (root / f"s{i:02d}.txt").write_text(f"{i}\n")
print(f"wrote {n} sequences to {root}")
