"""Canonical hashing of key parts, arrays and files (with a stat cache for source files)."""

from __future__ import annotations

import hashlib
import json
import math
import os
import stat
from collections.abc import Mapping
from pathlib import Path
from typing import Any

KEY_LENGTH = 40  # hex characters of sha256 kept in keys and digests
_CHUNK = 1 << 20


def _canonical(value: Any) -> Any:
    """JSON-able form with sorted mappings; floats by repr so 0.1 stays 0.1."""
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, list | tuple):
        return [_canonical(v) for v in value]
    if isinstance(value, float):
        if math.isnan(value) or math.isinf(value):
            return {"float": repr(value)}
        return value
    if isinstance(value, bool | int | str) or value is None:
        return value
    if hasattr(value, "dtype") and hasattr(value, "shape"):  # numpy array or scalar
        return {"array": array_digest(value)}
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot hash value of type {type(value).__name__}: {value!r}")


def canonical_json(value: Any) -> str:
    try:  # fast path: plain JSON data (the usual case for key parts)
        return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=False,
                          allow_nan=False)
    except (TypeError, ValueError):
        return json.dumps(_canonical(value), sort_keys=True, separators=(",", ":"),
                          ensure_ascii=False)


def digest_value(value: Any) -> str:
    """Stable digest of a JSON-like value (mappings, lists, numbers, strings, arrays)."""
    return hashlib.sha256(canonical_json(value).encode()).hexdigest()[:KEY_LENGTH]


def array_digest(arr: Any) -> str:
    """Digest of an array's dtype, shape and bytes (two arrays with equal bytes but other
    dtypes or shapes differ)."""
    import numpy as np

    a = np.ascontiguousarray(arr)
    h = hashlib.sha256()
    h.update(f"{a.dtype.str}|{a.shape}|".encode())
    if a.dtype.kind == "O":
        h.update(json.dumps([str(x) for x in a.ravel().tolist()]).encode())
    else:
        h.update(a.tobytes())
    return h.hexdigest()[:KEY_LENGTH]


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()[:KEY_LENGTH]


class StatCache:
    """(path → size, mtime, inode, digest) so unchanged source files are not re-read.

    Persisted as one JSON file; written atomically and only when something changed.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._entries: dict[str, list] | None = None
        self._dirty = False

    def _load(self) -> dict[str, list]:
        if self._entries is None:
            try:
                self._entries = json.loads(self.path.read_text())
            except (OSError, ValueError):
                self._entries = {}
        return self._entries

    def digest(self, path: Path) -> str:
        key = os.path.abspath(path)
        try:
            st = os.stat(key)
        except FileNotFoundError:
            raise FileNotFoundError(f"{path}: source file not found") from None
        if stat.S_ISDIR(st.st_mode):
            return self.digest_dir(Path(path))
        entries = self._load()
        sig = [st.st_size, st.st_mtime_ns, st.st_ino]
        hit = entries.get(key)
        if hit is not None and hit[:3] == sig:
            return hit[3]
        value = file_sha256(Path(path))
        entries[key] = [*sig, value]
        self._dirty = True
        return value

    def digest_dir(self, folder: Path) -> str:
        parts = {str(p.relative_to(folder)): self.digest(p)
                 for p in sorted(folder.rglob("*")) if p.is_file()}
        return digest_value(parts)

    def save(self) -> None:
        if not self._dirty or self._entries is None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(f"{self.path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(self._entries))
        os.replace(tmp, self.path)
        self._dirty = False
