"""A generated sequence folder summarised by content, and compared by value within tolerances.

Float kernels (BLAS, SIMD loops, OpenCV, torch) give last-bit-different results on another
processor, so a byte digest of float output matches only the machine that recorded it. The
summary keeps what is exact everywhere exactly (shapes, dtypes, integers, booleans, strings,
frame counts: as sha256 of their canonical bytes) and what is float by value (an evenly spaced
sample of every float array, its mean and mean absolute value; a few decoded video frames), so
that a reference small enough to commit checks a reproduction on any CPU.

    python tests/content_reference.py SEQ_FOLDER OUT_STEM   # writes OUT_STEM.json + OUT_STEM.npz
"""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FLOAT_SAMPLES = 512      # evenly spaced elements kept of each float array
VIDEO_FRAMES = 3         # decoded frames kept (first, middle, last), full resolution


@dataclass(frozen=True)
class Tolerances:
    """What no platform difference crosses, and a real change does. The values are SI (metres,
    radians) or pixels. Measured on one machine against its own reference, with torch's
    vector kernels off (ATEN_CPU_CAPABILITY=default: the grasp optimisation then takes another
    path), the largest difference was 3.7e-5 (a joint angle, rad), and 0.21 grey levels mean
    over a frame with 0.007 % of its pixels off by more than 16; numpy's SIMD and OpenBLAS's
    kernels switched down to older CPUs moved no value past 1e-5 relative. A changed noise draw
    moves values by millimetres or more. Integers and booleans stay exact: the thresholded ones
    (contact = distance < 3 mm) had no value within 10 µm of their threshold."""

    rtol: float = 1e-4
    atol: float = 2e-4                 # in the value's own unit (m, rad, px)
    video_mean_abs: float = 1.0        # grey levels, mean over pixels and channels
    video_far_share: float = 0.0005    # share of pixels allowed to differ by more than video_far
    video_far: int = 16


def _digest(a: np.ndarray) -> str:
    a = np.ascontiguousarray(a)
    canon = a.astype(a.dtype.newbyteorder("<")) if a.dtype.kind in "iuf" else a
    return hashlib.sha256(str(a.shape).encode() + str(a.dtype.kind).encode() + canon.tobytes()).hexdigest()


def _array_entry(name: str, a: np.ndarray, floats: dict[str, np.ndarray]) -> dict:
    entry = {"shape": list(a.shape), "dtype": a.dtype.str.lstrip("<>|=")}
    if a.dtype.kind == "f":
        flat = a.astype(np.float64).ravel()
        idx = np.unique(np.linspace(0, flat.size - 1, min(flat.size, FLOAT_SAMPLES)).astype(np.int64)) \
            if flat.size else np.zeros(0, np.int64)
        # the sample, the whole array's mean and mean |value|, and per row (frame) the min, max
        # and mean, so that a change confined to a few frames shows too
        per_row = a.ndim > 1 and 0 < len(a) <= FLOAT_SAMPLES  # frames, not mesh vertices
        rows = a.astype(np.float64).reshape(len(a), -1) if per_row else np.zeros((0, 1))
        floats[name] = np.concatenate([
            flat[idx], [flat.mean() if flat.size else 0.0, np.abs(flat).mean() if flat.size else 0.0],
            rows.min(axis=1), rows.max(axis=1), rows.mean(axis=1)])
    else:
        entry["sha256"] = _digest(a)
    return entry


def _split_numbers(tokens: list[str], name: str, floats: dict[str, np.ndarray]) -> dict:
    """Text as its non-float tokens (exact) and its float tokens (by value)."""
    words, numbers = [], []
    for tok in tokens:
        try:
            int(tok)
            words.append(tok)
            continue
        except ValueError:
            pass
        try:
            numbers.append(float(tok))
            words.append("<f>")
        except ValueError:
            words.append(tok)
    floats[name] = np.asarray(numbers, dtype=np.float64)
    return {"tokens_sha256": hashlib.sha256(" ".join(words).encode()).hexdigest()}


def _json_entry(value, name: str, floats: dict[str, np.ndarray]):
    """JSON with every float replaced by a placeholder (its values go to `floats`, in order)."""
    numbers: list[float] = []

    def strip(v):
        if isinstance(v, float):
            numbers.append(v)
            return "<f>"
        if isinstance(v, dict):
            return {k: strip(x) for k, x in v.items()}
        if isinstance(v, list):
            return [strip(x) for x in v]
        return v
    skeleton = strip(value)
    floats[name] = np.asarray(numbers, dtype=np.float64)
    return {"skeleton": skeleton}


def _video_entry(path: Path, name: str, frames_out: dict[str, np.ndarray]) -> dict:
    from c2dex_flow.io.video import read_video

    info, frames = read_video(path)
    keep = sorted({0, len(frames) // 2, len(frames) - 1})[:VIDEO_FRAMES]
    for i in keep:
        frames_out[f"{name}#frame{i}"] = frames[i]
    return {"n_frames": len(frames), "shape": list(frames.shape[1:]), "fps": round(float(info.fps), 3),
            "kept": keep, "frame_means": [round(float(f.mean()), 2) for f in frames]}


def summarise(folder: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """(summary, arrays): the JSON-able summary of every file under `folder`, and its float
    samples and kept video frames by name."""
    import trimesh

    folder = Path(folder)
    summary: dict[str, dict] = {}
    arrays: dict[str, np.ndarray] = {}
    for f in sorted(p for p in folder.rglob("*") if p.is_file()):
        rel = str(f.relative_to(folder))
        if f.suffix == ".npz":
            with np.load(f) as z:
                summary[rel] = {k: _array_entry(f"{rel}::{k}", z[k], arrays) for k in sorted(z.files)}
        elif f.suffix == ".json":
            summary[rel] = _json_entry(json.loads(f.read_text()), rel, arrays)
        elif f.suffix in (".txt", ".obj"):
            summary[rel] = _split_numbers(f.read_text().split(), rel, arrays)
        elif f.suffix == ".glb":
            mesh = trimesh.load(f, force="mesh")
            summary[rel] = {"vertices": _array_entry(f"{rel}::vertices", np.asarray(mesh.vertices), arrays),
                            "faces": _array_entry(f"{rel}::faces", np.asarray(mesh.faces), arrays)}
        elif f.suffix == ".mp4":
            summary[rel] = _video_entry(f, rel, arrays)
        else:
            raise ValueError(f"{f}: no content summary for a {f.suffix or 'suffix-less'} file")
    return summary, arrays


def _close(name: str, got: np.ndarray, ref: np.ndarray, tol: Tolerances) -> str | None:
    if got.shape != ref.shape:
        return f"{name}: {got.size} float values, reference {ref.size}"
    bad = ~np.isclose(got, ref, rtol=tol.rtol, atol=tol.atol)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        return (f"{name}: {int(bad.sum())}/{ref.size} values differ beyond rtol {tol.rtol:g}, "
                f"atol {tol.atol:g} (first: {got[i]:.6g} vs {ref[i]:.6g})")
    return None


def _frames_close(name: str, got: np.ndarray, ref: np.ndarray, tol: Tolerances) -> str | None:
    if got.shape != ref.shape:
        return f"{name}: frame shape {got.shape}, reference {ref.shape}"
    diff = np.abs(got.astype(np.int16) - ref.astype(np.int16))
    mean, far = float(diff.mean()), float((diff.max(axis=-1) > tol.video_far).mean())
    if mean > tol.video_mean_abs or far > tol.video_far_share:
        return (f"{name}: mean |Δ| {mean:.3f} grey levels (≤ {tol.video_mean_abs}), "
                f"{100 * far:.2f} % of pixels off by > {tol.video_far} (≤ {100 * tol.video_far_share} %)")
    return None


def compare(got: tuple[dict, dict[str, np.ndarray]], ref: tuple[dict, dict[str, np.ndarray]],
            tol: Tolerances = Tolerances()) -> list[str]:
    """Every difference between two summaries beyond the tolerances, one line each (empty: equal)."""
    (gs, ga), (rs, ra) = got, ref
    problems = [f"{k}: missing" for k in sorted(rs.keys() - gs.keys())]
    problems += [f"{k}: not in the reference" for k in sorted(gs.keys() - rs.keys())]
    for rel in sorted(rs.keys() & gs.keys()):
        g, r = gs[rel], rs[rel]
        if rel.endswith(".mp4"):
            exact = {k: v for k, v in r.items() if k != "frame_means"}
            if {k: g.get(k) for k in exact} != exact:
                problems.append(f"{rel}: {({k: g.get(k) for k in exact})} != {exact}")
                continue
            means = np.abs(np.asarray(g["frame_means"]) - np.asarray(r["frame_means"]))
            if means.max() > tol.video_mean_abs:
                problems.append(f"{rel}: frame {int(means.argmax())}'s mean grey level differs "
                                f"by {means.max():.2f}")
        elif g != r:
            problems.append(f"{rel}: exact content (shapes, dtypes, integers, text) differs")
    for name in sorted(ra.keys() & ga.keys()):
        check = _frames_close if "#frame" in name else _close
        msg = check(name, ga[name], ra[name], tol)
        if msg:
            problems.append(msg)
    problems += [f"{k}: values missing" for k in sorted(ra.keys() - ga.keys())]
    return problems


def save(summary_arrays: tuple[dict, dict[str, np.ndarray]], stem: Path) -> None:
    summary, arrays = summary_arrays
    Path(f"{stem}.json").write_text(json.dumps(summary, indent=1, sort_keys=True) + "\n")
    np.savez_compressed(f"{stem}.npz", **arrays)


def load(stem: Path) -> tuple[dict, dict[str, np.ndarray]]:
    summary = json.loads(Path(f"{stem}.json").read_text())
    with np.load(f"{stem}.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    return summary, arrays


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__.strip().splitlines()[-1].strip())
    save(summarise(Path(sys.argv[1])), Path(sys.argv[2]))
