"""DexYCB (NVlabs/dex-ycb-toolkit) on-disk layout: sequences, calibration, poses, models.

Layout (see docs/formats.md §DexYCB):
  <root>/<YYYYMMDD>-subject-XX/<YYYYMMDD_HHMMSS>/{meta.yml, pose.npz, <serial>/color_%06d.jpg}
  <root>/calibration/intrinsics/<serial>_640x480.yml        color: {fx, fy, ppx, ppy}
  <root>/calibration/extrinsics_<id>/extrinsics.yml          camera→world [R|t] per serial
  <root>/calibration/mano_<id>/mano.yml                      betas (10)
  <root>/models/<class>/textured_simple.obj                  metres
`pose.npz`: pose_y (T, n_obj, 7) = qx qy qz qw tx ty tz object→world (missing = 0 0 0 1 0 0 0);
pose_m (T, 1, 51) = global axis-angle (3), 45 PCA coefficients, translation (3) (missing = 0).
The world frame is the master camera's frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from .errors import FormatError
from .poses import pose_matrix, quat_xyzw_to_matrix

YCB_CLASSES = {
    1: "002_master_chef_can", 2: "003_cracker_box", 3: "004_sugar_box", 4: "005_tomato_soup_can",
    5: "006_mustard_bottle", 6: "007_tuna_fish_can", 7: "008_pudding_box", 8: "009_gelatin_box",
    9: "010_potted_meat_can", 10: "011_banana", 11: "019_pitcher_base", 12: "021_bleach_cleanser",
    13: "024_bowl", 14: "025_mug", 15: "035_power_drill", 16: "036_wood_block", 17: "037_scissors",
    18: "040_large_marker", 19: "051_large_clamp", 20: "052_extra_large_clamp", 21: "061_foam_brick",
}
SERIALS = ("836212060125", "839512060362", "840412060917", "841412060263", "932122060857",
           "932122060861", "932122061900", "932122062010")
FPS_UNCERTAIN = 25.0  # handover-sim's 0.04 s step; the toolkit states no rate (formats.md §4)
_MISSING_OBJECT = np.array([0, 0, 0, 1, 0, 0, 0], np.float64)


def _yaml(path: Path) -> dict:
    if not path.is_file():
        raise FormatError(path, "file not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise FormatError(path, f"invalid YAML: {exc}".splitlines()[0]) from None
    if not isinstance(data, dict):
        raise FormatError(path, "expected a mapping")
    return data


def _require(path: Path, data: dict, keys: tuple[str, ...]) -> None:
    missing = [k for k in keys if k not in data]
    if missing:
        raise FormatError(path, f"missing keys {', '.join(missing)}")


def sequence_id(subject: str, seq: str) -> str:
    """Pipeline sequence id for <subject>/<seq> (no '/': ids become file names)."""
    return f"{subject}__{seq}"


def list_sequences(root: Path | str, list_file: Path | str | None = None) -> list[str]:
    """All sequences under root, or those named in a list file (lines `subject/seq`)."""
    root = Path(root)
    if not root.is_dir():
        raise FormatError(root, "DexYCB root not found")
    if list_file is not None:
        path = Path(list_file)
        if not path.is_file():
            raise FormatError(path, "sequence list not found")
        names = [ln.strip() for ln in path.read_text().splitlines() if ln.strip() and ln[0] != "#"]
        out = []
        for name in names:
            subject, _, seq = name.replace("__", "/").partition("/")
            if not (root / subject / seq / "meta.yml").is_file():
                raise FormatError(path, f"lists {name}, which has no meta.yml under {root}")
            out.append(sequence_id(subject, seq))
        return out
    return sorted(sequence_id(m.parent.parent.name, m.parent.name)
                  for m in root.glob("*-subject-*/*/meta.yml"))


@dataclass
class DexYCBSequence:
    root: Path
    subject: str
    name: str
    meta: dict

    @property
    def folder(self) -> Path:
        return self.root / self.subject / self.name

    @property
    def serials(self) -> list[str]:
        return [str(s) for s in self.meta["serials"]]

    @property
    def num_frames(self) -> int:
        return int(self.meta["num_frames"])

    @property
    def ycb_ids(self) -> list[int]:
        return [int(i) for i in self.meta["ycb_ids"]]

    @property
    def grasped_ycb_id(self) -> int:
        return self.ycb_ids[int(self.meta["ycb_grasp_ind"])]

    @property
    def mano_calib(self) -> str:
        """The MANO calibration id (a one-item list in the real meta.yml files)."""
        calib = self.meta["mano_calib"]
        return str(calib[0] if isinstance(calib, list) else calib)

    @property
    def side(self) -> str:
        return str(self.meta["mano_sides"][0])

    def object_model(self, ycb_id: int | None = None) -> Path:
        ycb_id = self.grasped_ycb_id if ycb_id is None else ycb_id
        path = self.root / "models" / YCB_CLASSES[ycb_id] / "textured_simple.obj"
        if not path.is_file():
            raise FormatError(path, "object model not found")
        return path

    def _pose_npz(self) -> dict[str, np.ndarray]:
        path = self.folder / "pose.npz"
        if not path.is_file():
            raise FormatError(path, "file not found")
        try:
            with np.load(path) as data:
                arrays = {k: data[k] for k in data.files}
        except Exception as exc:
            raise FormatError(path, f"cannot read npz: {exc}") from None
        _require(path, arrays, ("pose_y", "pose_m"))
        t, n_obj = self.num_frames, len(self.ycb_ids)
        if arrays["pose_y"].shape != (t, n_obj, 7):
            raise FormatError(path, f"pose_y has shape {arrays['pose_y'].shape}, expected ({t}, {n_obj}, 7)")
        if arrays["pose_m"].shape[0] != t or arrays["pose_m"].shape[-1] != 51:
            raise FormatError(path, f"pose_m has shape {arrays['pose_m'].shape}, expected ({t}, 1, 51)")
        for key in ("pose_y", "pose_m"):
            if not np.isfinite(arrays[key]).all():
                frame = int(np.argwhere(~np.isfinite(arrays[key]))[0][0])
                raise FormatError(path, f"{key} contains NaN or inf at frame {frame}")
        return arrays

    def object_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """(T, n_obj, 4, 4) object→world, and (T, n_obj) validity."""
        pose_y = self._pose_npz()["pose_y"].astype(np.float64)
        valid = ~np.all(np.isclose(pose_y, _MISSING_OBJECT), axis=-1)
        return pose_matrix(quat_xyzw_to_matrix(pose_y[..., :4]), pose_y[..., 4:]), valid

    def hand_pca(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """global axis-angle (T,3), PCA coefficients (T,45), translation (T,3), validity (T,)."""
        pose_m = self._pose_npz()["pose_m"].reshape(self.num_frames, -1)[:, :51].astype(np.float64)
        valid = ~np.all(pose_m == 0, axis=-1)
        return pose_m[:, :3], pose_m[:, 3:48], pose_m[:, 48:51], valid

    def betas(self) -> np.ndarray:
        path = self.root / "calibration" / f"mano_{self.mano_calib}" / "mano.yml"
        data = _yaml(path)
        _require(path, data, ("betas",))
        betas = np.asarray(data["betas"], np.float64)
        if betas.shape != (10,):
            raise FormatError(path, f"betas has shape {betas.shape}, expected (10,)")
        return betas

    def intrinsics(self, serial: str) -> np.ndarray:
        path = self.root / "calibration" / "intrinsics" / f"{serial}_640x480.yml"
        data = _yaml(path)
        _require(path, data, ("color",))
        c = data["color"]
        _require(path, c, ("fx", "fy", "ppx", "ppy"))
        return np.array([[c["fx"], 0, c["ppx"]], [0, c["fy"], c["ppy"]], [0, 0, 1]], np.float64)

    def camera_to_world(self, serial: str) -> np.ndarray:
        """(4,4) camera→world, as stored (DexYCB's world = the master camera's frame)."""
        path = self.root / "calibration" / f"extrinsics_{self.meta['extrinsics']}" / "extrinsics.yml"
        data = _yaml(path)
        _require(path, data, ("extrinsics",))
        ext = {str(k): v for k, v in data["extrinsics"].items()}  # YAML may read serials as ints
        if str(serial) not in ext:
            raise FormatError(path, f"no extrinsics for camera {serial}")
        values = np.asarray(ext[str(serial)], np.float64)
        if values.shape != (12,):
            raise FormatError(path, f"extrinsics of {serial} have {values.size} values, expected 12")
        out = np.eye(4)
        out[:3, :4] = values.reshape(3, 4)
        return out

    def world_to_camera(self, serial: str) -> np.ndarray:
        return np.linalg.inv(self.camera_to_world(serial))

    def color_frames(self, serial: str) -> list[Path]:
        folder = self.folder / serial
        frames = [folder / f"color_{i:06d}.jpg" for i in range(self.num_frames)]
        missing = [p.name for p in frames if not p.is_file()]
        if missing:
            raise FormatError(folder, f"missing {len(missing)} of {self.num_frames} color frames "
                                      f"(first: {missing[0]})")
        return frames


def load_sequence(root: Path | str, seq_id: str) -> DexYCBSequence:
    root = Path(root)
    subject, _, name = seq_id.replace("__", "/").partition("/")
    path = root / subject / name / "meta.yml"
    meta = _yaml(path)
    _require(path, meta, ("serials", "num_frames", "ycb_ids", "ycb_grasp_ind", "mano_sides",
                          "mano_calib", "extrinsics"))
    if not 0 <= int(meta["ycb_grasp_ind"]) < len(meta["ycb_ids"]):
        raise FormatError(path, f"ycb_grasp_ind {meta['ycb_grasp_ind']} outside ycb_ids")
    for i in meta["ycb_ids"]:
        if int(i) not in YCB_CLASSES:
            raise FormatError(path, f"unknown YCB class id {i} (1..21)")
    return DexYCBSequence(root, subject, name, meta)
