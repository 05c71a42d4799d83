"""Reading and checking helpers shared by the importers; every problem is a one-line `FormatError`.

Readers (`read_npz`, `read_json`, `read_text_matrix`) turn missing, truncated or unparsable files
into `FormatError(path, problem)`; checkers validate keys, symbolic shapes shared across keys,
finiteness and rotations, and name the first offending index. `atomic_*` writers never leave a
half-written file: they write a temporary sibling and rename it into place.
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from c2dex_flow.io.errors import FormatError
from c2dex_flow.io.poses import ROTATION_ATOL, rotation_defect

Dim = int | str  # a size, or a symbol bound across arrays; a trailing `...` in a shape allows any rest


def _reason(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


# ---------------------------------------------------------------- reading


def require_file(path: Path | str) -> Path:
    """The path as a Path if it is an existing file, else FormatError."""
    path = Path(path)
    if not path.is_file():
        raise FormatError(path, "no such file" if not path.exists() else "is not a file")
    return path


def require_dir(path: Path | str) -> Path:
    """The path as a Path if it is an existing directory, else FormatError."""
    path = Path(path)
    if not path.is_dir():
        raise FormatError(path, "no such directory" if not path.exists() else "is not a directory")
    return path


def read_npz(path: Path | str) -> dict[str, np.ndarray]:
    """All arrays of an .npz (read eagerly, no pickles), or FormatError if missing/truncated/corrupt."""
    path = require_file(path)
    try:
        data = np.load(path, allow_pickle=False)
        if isinstance(data, np.lib.npyio.NpzFile):
            with data:
                return {key: np.asarray(data[key]) for key in data.files}
    except ValueError as exc:
        if "allow_pickle" in str(exc):
            raise FormatError(path, "holds pickled object arrays; expected numeric arrays") from exc
        raise FormatError(path, f"not a readable npz archive (truncated?): {_reason(exc)}") from exc
    except Exception as exc:  # BadZipFile, EOFError, OSError, zlib.error from a damaged member
        raise FormatError(path, f"not a readable npz archive (truncated?): {_reason(exc)}") from exc
    raise FormatError(path, "holds a single .npy array, expected an .npz archive")


def read_json(path: Path | str) -> Any:
    """Parsed JSON, or FormatError naming the line and column of a syntax error."""
    path = require_file(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise FormatError(path, f"not UTF-8 text: {_reason(exc)}") from exc
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(path, f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from exc


def read_text_matrix(path: Path | str) -> np.ndarray:
    """A whitespace-separated numeric table (as written by `np.savetxt`), float64 2-D."""
    path = require_file(path)
    try:
        return np.atleast_2d(np.loadtxt(path, dtype=np.float64, ndmin=2))
    except Exception as exc:
        raise FormatError(path, f"not a numeric text matrix: {_reason(exc)}") from exc


def as_float_array(path: Path | str, name: str, value: Any) -> np.ndarray:
    """A JSON value (nested lists of numbers) as a float64 array, or FormatError."""
    if isinstance(value, bool) or value is None:
        raise FormatError(path, f"{name} must be numeric, got {value!r}")
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise FormatError(path, f"{name} must be a (nested) list of numbers: {_reason(exc)}") from exc
    return array


def require_numeric(path: Path | str, name: str, array: np.ndarray) -> np.ndarray:
    """The array as float64 if its dtype is numeric or boolean, else FormatError."""
    if not (np.issubdtype(array.dtype, np.number) or array.dtype == np.bool_):
        raise FormatError(path, f"{name} has dtype {array.dtype}, expected a numeric array")
    return np.asarray(array, dtype=np.float64)


# ---------------------------------------------------------------- checking


def require_keys(path: Path | str, present: Iterable[str], required: Sequence[str]) -> None:
    """FormatError 'missing keys a, b' when any of `required` is not in `present`."""
    have = set(present)
    missing = [key for key in required if key not in have]
    if missing:
        raise FormatError(path, f"missing key{'s' if len(missing) > 1 else ''} {', '.join(missing)}")


def format_shape(shape: Sequence[Dim]) -> str:
    """(B, T, 15, 3) style text for a concrete or symbolic shape."""
    inner = ", ".join("..." if d is Ellipsis else str(d) for d in shape)
    return f"({inner},)" if len(shape) == 1 else f"({inner})"


@dataclass
class ShapeChecker:
    """Checks arrays against symbolic shapes; a symbol (e.g. "T") is bound by the first array using it."""

    path: Path
    bound: dict[str, tuple[int, str]] = field(default_factory=dict)

    def check(self, name: str, array: np.ndarray, expected: Sequence[Dim]) -> None:
        shape = tuple(int(d) for d in np.shape(array))
        problem = f"{name} has shape {format_shape(shape)}, expected {format_shape(expected)}"
        open_end = len(expected) > 0 and expected[-1] is Ellipsis
        fixed = tuple(expected[:-1]) if open_end else tuple(expected)
        if len(shape) < len(fixed) or (not open_end and len(shape) != len(fixed)):
            raise FormatError(self.path, problem)
        new: dict[str, tuple[int, str]] = {}
        for got, want in zip(shape[: len(fixed)], fixed, strict=True):
            if isinstance(want, int):
                if got != want:
                    raise FormatError(self.path, problem)
                continue
            value, source = self.bound.get(want) or new.get(want) or (got, name)
            if got != value:
                raise FormatError(self.path, f"{problem} with {want}={value} as in {source}")
            new[want] = (value, source)
        self.bound.update(new)

    def value(self, symbol: str) -> int:
        """The size bound to a symbol."""
        return self.bound[symbol][0]


def _where(index: Sequence[int], axes: Sequence[str]) -> str:
    parts = [f"{axis} {int(i)}" for axis, i in zip(axes, index, strict=False)]
    return (" at " + " ".join(parts)) if parts else ""


def check_finite(path: Path | str, name: str, array: np.ndarray, axes: Sequence[str] = ()) -> None:
    """FormatError 'trans contains NaN at track 0 frame 17' naming the first non-finite entry."""
    array = np.asarray(array)
    bad = ~np.isfinite(array)
    if not bad.any():
        return
    first = tuple(np.argwhere(bad)[0])
    kind = "NaN" if np.isnan(array[first]) else "inf"
    count = int(bad.sum())
    more = f" ({count} non-finite values in all)" if count > 1 else ""
    raise FormatError(path, f"{name} contains {kind}{_where(first, axes)}{more}")


def check_rotations(path: Path | str, name: str, R: np.ndarray, axes: Sequence[str] = (),
                    atol: float = ROTATION_ATOL) -> None:
    """FormatError naming the first (..., 3, 3) matrix that is not orthonormal with det +1."""
    R = np.asarray(R, dtype=np.float64)
    check_finite(path, name, R, axes)
    ortho, det = rotation_defect(R)
    bad = (ortho > atol) | (np.abs(det - 1.0) > atol)
    if bad.any():
        first = tuple(np.argwhere(bad)[0]) if bad.ndim else ()
        raise FormatError(path, f"{name} is not a rotation{_where(first, axes)}: "
                                f"max |R^T R - I| = {float(ortho[first]):.3g}, det = {float(det[first]):.4g}")


def check_pose_matrices(path: Path | str, name: str, T: np.ndarray, axes: Sequence[str] = (),
                        atol: float = ROTATION_ATOL) -> None:
    """Check (..., 4, 4) rigid poses: finite, last row (0, 0, 0, 1), rotation block orthonormal."""
    T = np.asarray(T, dtype=np.float64)
    check_finite(path, name, T, axes)
    bad = np.abs(T[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=-1) > 1e-6
    if bad.any():
        first = tuple(np.argwhere(bad)[0]) if bad.ndim else ()
        row = " ".join(f"{v:g}" for v in T[first][3])
        raise FormatError(path, f"{name} has last row [{row}]{_where(first, axes)}, expected [0 0 0 1]")
    check_rotations(path, name, T[..., :3, :3], axes, atol)


def check_positive(path: Path | str, name: str, values: np.ndarray) -> None:
    """FormatError when any value is not > 0."""
    values = np.asarray(values, dtype=np.float64)
    if not np.all(values > 0):
        raise FormatError(path, f"{name} must be positive, got {np.array2string(values, precision=6)}")


# ---------------------------------------------------------------- atomic writing


def atomic_write_bytes(path: Path | str, data: bytes) -> Path:
    """Write bytes through a temporary sibling renamed into place (creating parent directories)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as handle:
            handle.write(data)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def atomic_write_text(path: Path | str, text: str) -> Path:
    """Atomically write UTF-8 text."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: Path | str, obj: Any) -> Path:
    """Atomically write JSON (indented, trailing newline)."""
    return atomic_write_text(path, json.dumps(obj, indent=2) + "\n")


def atomic_save_npz(path: Path | str, arrays: Mapping[str, np.ndarray]) -> Path:
    """Atomically write an uncompressed .npz (what `np.savez` writes) holding `arrays`."""
    buffer = io.BytesIO()
    np.savez(buffer, **{key: np.asarray(value) for key, value in arrays.items()})
    return atomic_write_bytes(path, buffer.getvalue())


def poses_and_frames(poses, frame_ids, ids_name: str = "frame_ids"):
    """(poses (N, 4, 4) float64, ids (N,) int64) for a pose writer; ids default to 0..N-1."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ValueError(f"poses has shape {poses.shape}, expected (N, 4, 4)")
    ids = np.arange(len(poses)) if frame_ids is None else np.asarray(frame_ids, dtype=np.int64)
    if ids.shape != (len(poses),) or len(set(ids.tolist())) != len(ids) or np.any(ids < 0):
        raise ValueError(f"{ids_name} must be {len(poses)} distinct non-negative integers")
    return poses, ids
