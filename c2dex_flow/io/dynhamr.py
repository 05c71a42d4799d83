"""Dyn-HaMR world results: `<run>/<stage>/<seq>_<iter:06d>_world_results.npz` (read, check, write).

Layout and conventions (docs/formats.md §Dyn-HaMR; ZhengdiYu/Dyn-HaMR optim/base_scene.py,
optim/params.py, body_model/utils.py): per track b (B = 1 or 2, track id = is_right) and frame t,
`trans`, `root_orient` (axis-angle) and `pose_body` (15 x 3 axis-angle, full pose, no PCA, no hand
mean: flat_hand_mean) drive the RIGHT MANO in the world frame; `cam_R`, `cam_t` map world ->
OpenCV camera (`cam_t` already scaled by `world_scale`); `intrins` = (fx, fy, cx, cy) of frame 0.

Left hands: Dyn-HaMR evaluates a left track (is_right = 0) with the RIGHT MANO and then negates
x of the world vertices and joints (and flips the face winding). `HandTrack.mirrored` records this;
`HandTrack.as_left_mano()` gives the equivalent parameters for a true left MANO.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np

from c2dex_flow.io.errors import FormatError
from c2dex_flow.io.validate import (
    ShapeChecker,
    atomic_save_npz,
    atomic_write_json,
    check_finite,
    check_positive,
    check_rotations,
    read_json,
    read_npz,
    require_dir,
    require_keys,
    require_numeric,
)

Side = Literal["left", "right"]
REQUIRED_KEYS = ("trans", "root_orient", "pose_body", "betas", "is_right", "cam_R", "cam_t", "intrins")
_RESULTS_RE = re.compile(r"^(?P<seq>.+)_(?P<iter>\d{6})_world_results\.npz$")
_MIRROR_AA = np.array([1.0, -1.0, -1.0])  # S R(w) S = R(w * (1, -1, -1)) for S = diag(-1, 1, 1)
_MIRROR_T = np.array([-1.0, 1.0, 1.0])
_TF = ("track", "frame")
_SPECS: dict[str, tuple[tuple, tuple[str, ...]]] = {  # key: (shape, axis names)
    "trans": (("B", "T", 3), _TF), "root_orient": (("B", "T", 3), _TF),
    "pose_body": (("B", "T", 15, 3), _TF), "betas": (("B", 10), ("track",)), "is_right": (("B", "T"), _TF),
    "cam_R": (("B", "T", 3, 3), _TF), "cam_t": (("B", "T", 3), _TF), "intrins": ((4,), ()),
    "latent_pose": (("B", "T", ...), _TF),  # (B, T, 15, 3); a latent code if a pose prior was used
    "init_body_pose": (("B", "T", 15, 3), _TF),
    "cam_f": (("T", 2), ("frame",)),
}


@dataclass(frozen=True, eq=False)
class HandTrack:
    """One hand over T frames, world frame (metres, radians), with the world -> camera extrinsics.

    `mirrored` is True for a Dyn-HaMR left hand: the parameters drive the RIGHT MANO and the
    world hand is that output with x negated (faces re-wound).
    """

    side: Side
    index: int
    trans: np.ndarray  # (T, 3) MANO transl
    root_orient: np.ndarray  # (T, 3) global orientation, axis-angle
    pose_body: np.ndarray  # (T, 15, 3) finger joints, axis-angle, flat_hand_mean
    betas: np.ndarray  # (10,)
    cam_R: np.ndarray  # (T, 3, 3) world -> camera rotation
    cam_t: np.ndarray  # (T, 3) world -> camera translation (metres)
    K: np.ndarray  # (3, 3) intrinsics
    mirrored: bool

    @property
    def num_frames(self) -> int:
        return int(self.trans.shape[0])

    def as_left_mano(self) -> HandTrack:
        """For a mirrored left track: the parameters of a true left MANO giving the same world hand.

        Axis-angles times (1, -1, -1) and transl times (-1, 1, 1); exact when MANO_LEFT is the mirror
        image of MANO_RIGHT (true for smplx's MANO_LEFT after its known shapedirs[:, 0] sign fix).
        A non-mirrored track is returned unchanged.
        """
        if not self.mirrored:
            return self
        return replace(self, trans=self.trans * _MIRROR_T, root_orient=self.root_orient * _MIRROR_AA,
                       pose_body=self.pose_body * _MIRROR_AA, mirrored=False)


@dataclass(frozen=True, eq=False)
class DynHamrResult:
    """The arrays of one `*_world_results.npz` (float64), B tracks x T frames."""

    trans: np.ndarray  # (B, T, 3)
    root_orient: np.ndarray  # (B, T, 3)
    pose_body: np.ndarray  # (B, T, 15, 3)
    betas: np.ndarray  # (B, 10)
    is_right: np.ndarray  # (B, T), 0 = left, 1 = right
    cam_R: np.ndarray  # (B, T, 3, 3) world -> camera, repeated per track
    cam_t: np.ndarray  # (B, T, 3)
    intrins: np.ndarray  # (4,) fx, fy, cx, cy
    world_scale: float | None = None
    latent_pose: np.ndarray | None = None  # (B, T, 15, 3) = pose_body without a pose prior, else (B, T, D)
    init_body_pose: np.ndarray | None = None  # (B, T, 15, 3), HaMeR initialisation
    cam_f: np.ndarray | None = None  # (T, 2), only when cameras were optimised
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    path: Path | None = None

    @property
    def num_tracks(self) -> int:
        return int(self.trans.shape[0])

    @property
    def num_frames(self) -> int:
        return int(self.trans.shape[1])

    @property
    def K(self) -> np.ndarray:
        """(3, 3) pinhole intrinsics from `intrins`."""
        fx, fy, cx, cy = self.intrins
        return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])

    @property
    def sides(self) -> tuple[Side, ...]:
        """The side of each track, in track order."""
        return tuple("right" if v > 0.5 else "left" for v in self.is_right[:, 0])

    def track(self, side: Side) -> HandTrack:
        """The right or left hand's arrays; FormatError if the file has no such track."""
        if side not in ("left", "right"):
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")
        if side not in self.sides:
            raise FormatError(self.path or "<DynHamrResult>",
                              f"no {side}-hand track (tracks: {', '.join(self.sides)})")
        b = self.sides.index(side)
        return HandTrack(side=side, index=b, trans=self.trans[b], root_orient=self.root_orient[b],
                         pose_body=self.pose_body[b], betas=self.betas[b], cam_R=self.cam_R[b],
                         cam_t=self.cam_t[b], K=self.K, mirrored=side == "left")


# ---------------------------------------------------------------- validation


def check_world_results(path: Path | str, arrays: dict[str, np.ndarray]) -> DynHamrResult:
    """Validate the arrays of a world-results file and return them as a `DynHamrResult`."""
    path = Path(path)
    require_keys(path, arrays, REQUIRED_KEYS)
    a = {key: require_numeric(path, key, np.asarray(value)) if key in _SPECS or key == "world_scale"
         else np.asarray(value) for key, value in arrays.items()}
    if a["is_right"].ndim == 3 and a["is_right"].shape[-1] == 1:
        a["is_right"] = a["is_right"][..., 0]
    shapes = ShapeChecker(path)
    for key, (spec, _) in _SPECS.items():
        if key in a:
            shapes.check(key, a[key], spec)
    B, T = shapes.value("B"), shapes.value("T")
    if B not in (1, 2):
        raise FormatError(path, f"has B={B} hand tracks, expected 1 or 2")
    if T < 1:
        raise FormatError(path, "has T=0 frames")
    for key, (_, axes) in _SPECS.items():
        if key in a:
            check_finite(path, key, a[key], axes)
    _check_is_right(path, a["is_right"])
    check_rotations(path, "cam_R", a["cam_R"], ("track", "frame"))
    if B == 2:
        for key in ("cam_R", "cam_t"):
            diff = np.abs(a[key][0] - a[key][1]).reshape(T, -1).max(axis=1)
            if np.any(diff > 1e-5):
                raise FormatError(path, f"{key} differs between tracks 0 and 1 at frame "
                                        f"{int(np.argmax(diff > 1e-5))}; expected one shared camera")
    check_positive(path, "intrins focal (fx, fy)", a["intrins"][:2])
    world_scale = None
    if "world_scale" in a:
        ws = a["world_scale"]
        if ws.size != 1:
            raise FormatError(path, f"world_scale has shape {tuple(ws.shape)}, expected (1, 1)")
        check_finite(path, "world_scale", ws)
        check_positive(path, "world_scale", ws)
        world_scale = float(ws.reshape(()))
    known = set(_SPECS) | {"world_scale"}
    return DynHamrResult(
        trans=a["trans"], root_orient=a["root_orient"], pose_body=a["pose_body"], betas=a["betas"],
        is_right=a["is_right"], cam_R=a["cam_R"], cam_t=a["cam_t"], intrins=a["intrins"],
        world_scale=world_scale, latent_pose=a.get("latent_pose"), init_body_pose=a.get("init_body_pose"),
        cam_f=a.get("cam_f"), extras={k: v for k, v in a.items() if k not in known}, path=path)


def _check_is_right(path: Path, is_right: np.ndarray) -> None:
    off = np.minimum(np.abs(is_right), np.abs(is_right - 1.0)) > 1e-6
    if off.any():
        b, t = np.argwhere(off)[0]
        raise FormatError(path, f"is_right is {is_right[b, t]:g} at track {b} frame {t}, expected 0 or 1")
    side = is_right > 0.5
    for b in range(is_right.shape[0]):
        if not np.all(side[b] == side[b, 0]):
            t = int(np.argmax(side[b] != side[b, 0]))
            raise FormatError(path, f"is_right changes within track {b} at frame {t}; one side per track")
    if is_right.shape[0] == 2 and side[0, 0] == side[1, 0]:
        name = "right" if side[0, 0] else "left"
        raise FormatError(path, f"both tracks are {name} hands (is_right); expected one left and one right")


# ---------------------------------------------------------------- reading


def find_world_results(run_dir: Path | str, stage: str = "smooth_fit", seq: str | None = None) -> Path:
    """The `<seq>_<iter:06d>_world_results.npz` with the highest iteration in `<run_dir>/<stage>/`."""
    run_dir = require_dir(run_dir)
    stage_dir = run_dir / stage
    if not stage_dir.is_dir():
        present = sorted(p.name for p in run_dir.iterdir() if p.is_dir())
        raise FormatError(run_dir, f"no {stage}/ stage directory (has: {', '.join(present) or 'nothing'})")
    found: list[tuple[int, str, Path]] = []
    for p in stage_dir.iterdir():
        match = _RESULTS_RE.match(p.name)
        if match and p.is_file() and (seq is None or match["seq"] == seq):
            found.append((int(match["iter"]), match["seq"], p))
    if not found:
        present = sorted(p.name for p in stage_dir.iterdir())
        listing = ", ".join(present[:10]) + (f", ... ({len(present)} in all)" if len(present) > 10 else "")
        want = f"{seq}_<iter:06d>_world_results.npz" if seq else "<seq>_<iter:06d>_world_results.npz"
        raise FormatError(stage_dir, f"no {want} (has: {listing or 'nothing'})")
    seqs = sorted({s for _, s, _ in found})
    if len(seqs) > 1:
        raise FormatError(stage_dir, f"results of several sequences ({', '.join(seqs)}); pass seq=")
    return max(found)[2]


def load_dynhamr(path: Path | str) -> DynHamrResult:
    """Read and validate one Dyn-HaMR `*_world_results.npz`."""
    return check_world_results(path, read_npz(path))


@dataclass(frozen=True, eq=False)
class TrackInfo:
    """`track_info.json`: per track id (= is_right) its batch index and per-frame visibility."""

    index: dict[int, int]
    vis_mask: dict[int, np.ndarray]
    seq_interval: tuple[int, int] | None
    data_interval: tuple[int, int] | None


def load_track_info(run_dir: Path | str) -> TrackInfo:
    """Read `<run_dir>/track_info.json` ({"tracks": {tid: {"index", "vis_mask"}}, "meta": {...}})."""
    path = Path(run_dir) / "track_info.json"
    doc = read_json(path)
    if not isinstance(doc, dict) or not isinstance(doc.get("tracks"), dict):
        raise FormatError(path, 'expected an object with a "tracks" object')
    index: dict[int, int] = {}
    vis: dict[int, np.ndarray] = {}
    for tid, entry in doc["tracks"].items():
        if not isinstance(entry, dict) or "index" not in entry or "vis_mask" not in entry:
            raise FormatError(path, f'track {tid} needs "index" and "vis_mask"')
        try:
            index[int(tid)] = int(entry["index"])
            vis[int(tid)] = np.asarray(entry["vis_mask"], dtype=bool)
        except (TypeError, ValueError) as exc:
            raise FormatError(path, f"track {tid}: bad index or vis_mask ({exc})") from exc
    meta = doc.get("meta") or {}

    def interval(key: str) -> tuple[int, int] | None:
        value = meta.get(key)
        return None if value is None else (int(value[0]), int(value[1]))

    return TrackInfo(index=index, vis_mask=vis, seq_interval=interval("seq_interval"),
                     data_interval=interval("data_interval"))


# ---------------------------------------------------------------- writing


def world_results_path(run_dir: Path | str, seq: str, iteration: int, stage: str = "smooth_fit") -> Path:
    """`<run_dir>/<stage>/<seq>_<iteration:06d>_world_results.npz`."""
    return Path(run_dir) / stage / f"{seq}_{iteration:06d}_world_results.npz"


def write_dynhamr(path: Path | str, result: DynHamrResult) -> Path:
    """Write `result` as Dyn-HaMR does (float32 arrays; latent_pose, init_body_pose, world_scale).

    Missing optional arrays are filled as the real tool would: latent_pose = init_body_pose =
    pose_body, world_scale = 1. The result is validated first; the write is atomic.
    """
    path = Path(path)
    arrays: dict[str, np.ndarray] = {
        "trans": result.trans, "root_orient": result.root_orient, "pose_body": result.pose_body,
        "betas": result.betas, "is_right": result.is_right, "cam_R": result.cam_R, "cam_t": result.cam_t,
        "intrins": result.intrins,
        "latent_pose": result.pose_body if result.latent_pose is None else result.latent_pose,
        "init_body_pose": result.pose_body if result.init_body_pose is None else result.init_body_pose,
        "world_scale": np.full((1, 1), 1.0 if result.world_scale is None else result.world_scale),
    }
    if result.cam_f is not None:
        arrays["cam_f"] = result.cam_f
    arrays.update(result.extras)
    arrays = {key: np.asarray(value, dtype=np.float32) for key, value in arrays.items()}
    check_world_results(path, arrays)
    return atomic_save_npz(path, arrays)


def write_track_info(run_dir: Path | str, result: DynHamrResult,
                     vis_mask: np.ndarray | None = None, seq_interval: Sequence[int] | None = None) -> Path:
    """Write `<run_dir>/track_info.json`; vis_mask (B, T) defaults to all visible."""
    B, T = result.num_tracks, result.num_frames
    vis = np.ones((B, T), dtype=bool) if vis_mask is None else np.asarray(vis_mask, dtype=bool)
    if vis.shape != (B, T):
        raise ValueError(f"vis_mask has shape {vis.shape}, expected {(B, T)}")
    interval = [0, T] if seq_interval is None else [int(v) for v in seq_interval]
    tracks = {str(int(result.is_right[b, 0] > 0.5)): {"index": b, "vis_mask": vis[b].tolist()}
              for b in range(B)}
    doc = {"tracks": tracks, "meta": {"seq_interval": interval, "data_interval": interval}}
    return atomic_write_json(Path(run_dir) / "track_info.json", doc)


def write_dynhamr_run(run_dir: Path | str, seq: str, result: DynHamrResult, *, stage: str = "smooth_fit",
                      iteration: int = 0, vis_mask: np.ndarray | None = None) -> Path:
    """Create a Dyn-HaMR run directory: `<stage>/<seq>_<iter:06d>_world_results.npz` + `track_info.json`.

    Returns the npz path. Call again with another stage/iteration to add more result files.
    """
    run_dir = Path(run_dir)
    npz = write_dynhamr(world_results_path(run_dir, seq, iteration, stage), result)
    write_track_info(run_dir, result, vis_mask)
    return npz
