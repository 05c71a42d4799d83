"""SynthHOI settings: scene, timing, and the upstream-noise presets (easy / medium / hard).

Every noise level and its source is listed in docs/synthetic.md; `medium` is calibrated to
published errors of the upstream tools, `easy` halves it, `hard` multiplies it by 1.6 and
adds outliers.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace


@dataclass(frozen=True)
class HandNoise:
    """Dyn-HaMR-like errors of the hand trajectory (applied in the camera frame)."""

    joint_sigma: float = 0.11        # rad, per-joint axis-angle noise, temporally smoothed
    joint_bias: float = 0.06         # rad, per-sequence constant offset per joint
    root_sigma: float = 0.05         # rad, global-orientation jitter per frame
    trans_jitter: float = 0.003      # m, per-frame translation jitter
    drift: float = 0.012             # m, amplitude of slow translation drift over the sequence
    depth_scale_sigma: float = 0.04  # relative error of the distance along the camera ray
    occlusion_gain: float = 1.5      # noise × (1 + gain × occluded fraction of the hand)
    outlier_prob: float = 0.02       # per-frame probability of an outlier frame
    outlier_rot: float = 0.35        # rad, global rotation error of an outlier frame
    outlier_trans: float = 0.03      # m, translation error of an outlier frame
    betas_sigma: float = 0.3         # shape-vector noise (per sequence)
    smooth_frames: float = 2.0       # Gaussian smoothing (σ in frames) of the per-frame noise


@dataclass(frozen=True)
class ObjectPoseNoise:
    """FoundationPose-like per-frame object-pose errors (object → camera)."""

    trans_jitter: float = 0.003      # m
    rot_jitter: float = 0.015        # rad
    drift: float = 0.005             # m over the sequence
    rot_drift: float = 0.03          # rad over the sequence


@dataclass(frozen=True)
class MeshNoise:
    """SAM 3D Objects-like mesh errors."""

    scale_error: float = 0.05        # relative; sign drawn per sequence
    smoothing: int = 6               # Taubin smoothing iterations
    resample_edge: float = 0.006     # m, target edge length after resampling
    surface_noise: float = 0.0008    # m, normal-direction vertex noise
    depth_error: float = 0.03        # relative error of the depth used to make the pose metric


@dataclass(frozen=True)
class NoiseLevels:
    hand: HandNoise = field(default_factory=HandNoise)
    object_pose: ObjectPoseNoise = field(default_factory=ObjectPoseNoise)
    mesh: MeshNoise = field(default_factory=MeshNoise)

    def scaled(self, k: float, outlier_prob: float | None = None) -> NoiseLevels:
        def scale(obj, skip=("occlusion_gain", "smooth_frames", "smoothing", "resample_edge",
                             "outlier_prob")):
            return replace(obj, **{f: getattr(obj, f) * k for f in obj.__dataclass_fields__
                                   if f not in skip})
        hand = scale(self.hand)
        if outlier_prob is not None:
            hand = replace(hand, outlier_prob=outlier_prob)
        return NoiseLevels(hand, scale(self.object_pose), scale(self.mesh))


PRESETS: dict[str, NoiseLevels] = {
    "easy": NoiseLevels().scaled(0.5, outlier_prob=0.0),
    "medium": NoiseLevels(),
    "hard": NoiseLevels().scaled(1.6, outlier_prob=0.05),
}


@dataclass(frozen=True)
class SynthConfig:
    n: int = 4
    seed: int = 0
    difficulty: str = "medium"
    fps: float = 30.0
    width: int = 640
    height: int = 480
    fov_x_deg: float = 60.0           # a typical webcam: fx ≈ 554 px at 640 px
    min_frames: int = 60
    max_frames: int = 150
    objects: tuple[str, ...] = ()     # empty: the whole catalogue
    side: str = "right"

    def __post_init__(self) -> None:
        if self.difficulty not in PRESETS:
            raise ValueError(f"difficulty must be one of {', '.join(PRESETS)}, got {self.difficulty!r}")
        from .objects import CATALOG

        unknown = [o for o in self.objects if o not in CATALOG]
        if unknown:
            raise ValueError(f"unknown object(s) {', '.join(unknown)} (known: {', '.join(CATALOG)})")
        if self.n < 1:
            raise ValueError(f"n must be at least 1, got {self.n}")
        if not 30 <= self.min_frames <= self.max_frames:
            raise ValueError(f"need 30 ≤ min_frames ≤ max_frames, got {self.min_frames}, {self.max_frames}")

    @property
    def noise(self) -> NoiseLevels:
        return PRESETS[self.difficulty]
