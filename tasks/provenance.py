"""Where a sequence came from, for table captions."""

import json
from pathlib import Path


def generator(source) -> str:
    """What made the sequence: SynthHOI's `gt/meta.json` `generator`, else the dataset adapter."""
    gt = source.files.get("gt")
    meta = Path(gt) / "meta.json" if gt else None
    if meta is not None and meta.is_file():
        return str(json.loads(meta.read_text()).get("generator", "unknown"))
    return f"{source.adapter} adapter"
