"""SynthHOI settings: scene, timing, and the upstream-noise presets (easy / medium / hard).

Three generator versions (docs/synthetic.md):
  synthhoi-v1  the first benchmark, kept reproducible (same bytes for the same seed);
  synthhoi-v2  along-ray/lateral hand error, estimated intrinsics, a monocular RGB tracker's
               object error with jumps, slip / finger motion / regrasps in the holds,
               viewpoints all round the object, perception smoothing ≠ the method's;
  synthhoi-v3  the default: v2's perception noise, with manipulation over most of the
               sequence (long lifts and carries, rotations, holds, some place-and-release)
               and grasps that hold the object in the simulation-displacement test;
  synthhoi-v4  v3, keeping only sequences whose true hand, squeezed and welded to the truth,
               carries the object through the motion in the execution physics
               (`sim/human.py`; v3's 0.146 s SD lets through grasps no hand can carry).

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

GENERATORS = ("synthhoi-v1", "synthhoi-v2", "synthhoi-v3", "synthhoi-v4")
DEFAULT_GENERATOR = "synthhoi-v3"


@dataclass(frozen=True)
class HandNoiseV2:
    """Dyn-HaMR-like hand errors of synthhoi-v2, camera frame, split along the ray / lateral.

    The wrist error is an along-ray (depth) part and a lateral (image-plane) part, each a
    per-sequence constant + a slow drift + smoothed per-frame jitter; articulation and
    root-orientation errors are as in v1. Lengths in metres, angles in radians.
    """

    joint_sigma: float = 0.09        # per-joint axis-angle noise, temporally smoothed (v1: 0.11)
    joint_bias: float = 0.05         # per-sequence constant offset per joint (v1: 0.06)
    root_sigma: float = 0.05         # global-orientation jitter per frame
    depth_bias: float = 0.025        # σ of the per-sequence along-ray wrist offset
    depth_drift: float = 0.015       # largest excursion of the slow along-ray drift
    depth_jitter: float = 0.006      # σ of the per-frame along-ray jitter (smoothed)
    lateral_bias: float = 0.0025     # σ (per image axis) of the per-sequence lateral offset (≈ 2 px)
    lateral_drift: float = 0.003     # largest excursion of the slow lateral drift
    lateral_jitter: float = 0.0015   # σ (per image axis) of the per-frame lateral jitter
    occlusion_gain: float = 1.5      # jitter × (1 + gain × occluded share of the hand)
    outlier_prob: float = 0.02       # per-frame probability of an outlier frame
    outlier_rot: float = 0.35        # global rotation error of an outlier frame
    outlier_trans: float = 0.03      # translation error of an outlier frame
    betas_sigma: float = 0.3         # shape-vector noise (per sequence)


@dataclass(frozen=True)
class ObjectPoseNoiseV2:
    """Monocular RGB 6D-tracker errors (object → camera) of synthhoi-v2, camera frame."""

    depth_bias: float = 0.020        # σ of the per-sequence along-ray offset (metric-scale error)
    depth_drift: float = 0.012       # largest excursion of the slow along-ray drift
    depth_jitter: float = 0.004      # σ of the per-frame along-ray jitter (smoothed)
    lateral_jitter: float = 0.0015   # σ (per image axis) of the per-frame lateral jitter
    lateral_drift: float = 0.003     # largest excursion of the slow lateral drift
    rot_jitter: float = 0.02         # σ (per axis) of the per-frame rotation jitter (smoothed)
    rot_drift: float = 0.05          # largest excursion of the slow rotation drift
    jump_prob: float = 0.015         # per-frame probability that a jump starts
    jump_trans: float = 0.03         # translation of a jump (mostly along the ray)
    jump_rot: float = 0.25           # rotation of a jump
    jump_recovery: tuple[int, int] = (3, 8)  # frames over which a jump decays back


@dataclass(frozen=True)
class NoiseLevelsV2:
    hand: HandNoiseV2 = field(default_factory=HandNoiseV2)
    object_pose: ObjectPoseNoiseV2 = field(default_factory=ObjectPoseNoiseV2)
    mesh: MeshNoise = field(default_factory=MeshNoise)

    def scaled(self, k: float, outlier_prob: float | None = None,
               jump_prob: float | None = None) -> NoiseLevelsV2:
        skip = ("occlusion_gain", "smoothing", "resample_edge", "outlier_prob", "jump_prob",
                "jump_recovery")

        def scale(obj):
            return replace(obj, **{f: getattr(obj, f) * k for f in obj.__dataclass_fields__
                                   if f not in skip})
        hand, obj = scale(self.hand), scale(self.object_pose)
        if outlier_prob is not None:
            hand = replace(hand, outlier_prob=outlier_prob)
        if jump_prob is not None:
            obj = replace(obj, jump_prob=jump_prob)
        return NoiseLevelsV2(hand, obj, scale(self.mesh))


PRESETS_V2: dict[str, NoiseLevelsV2] = {
    "easy": NoiseLevelsV2().scaled(0.5, outlier_prob=0.0, jump_prob=0.0),
    "medium": NoiseLevelsV2(),
    "hard": NoiseLevelsV2().scaled(1.6, outlier_prob=0.05, jump_prob=0.03),
}


@dataclass(frozen=True)
class HoldV2:
    """What happens within a hold (grasp close → release) in synthhoi-v2 (ground truth)."""

    slip_mm: tuple[float, float] = (1.0, 4.0)     # total slip of the hand on the object
    slip_rot: float = 0.02                        # rad, largest rotational slip about the palm normal
    finger_amp: float = 0.05                      # rad, smooth finger flexion change within the hold
    regrasp_prob: float = 0.5                     # share of sequences with a regrasp
    regrasp_lift: float = 0.45                    # rad, extension of the lifted finger's joints
    regrasp_frames: tuple[int, int] = (8, 14)     # length of the lift-and-return
    max_penetration: float = 0.0018               # m, exact depth the hold may reach (GT sanity: 2 mm)


@dataclass(frozen=True)
class ViewV2:
    """Camera placement of synthhoi-v2."""

    far_side_share: float = 0.35                  # sequences with the camera behind the object
    hand_side_share: float = 0.3                  # … on the hand's side (±0.6 rad); the rest: anywhere
    elevation_deg: tuple[float, float] = (10.0, 65.0)
    distance_m: tuple[float, float] = (0.5, 0.8)
    smoothing_frames: tuple[tuple[float, float], ...] = ((0.5, 1.5), (3.0, 5.0))  # one range drawn


@dataclass(frozen=True)
class NoContact:
    """The no-contact sequence: the hand comes to a few cm of the object and retreats."""

    standoff_m: tuple[float, float] = (0.03, 0.06)  # palm-centre distance behind the grasp
    min_clearance: float = 0.01                     # m, every hand vertex stays this far away


@dataclass(frozen=True)
class MotionV3:
    """The object's scripted motion in synthhoi-v3 (ground truth; sources in docs/synthetic.md).

    Phase shares are of the sequence's frames; lengths in metres, angles in radians.
    """

    approach_share: tuple[float, float] = (0.08, 0.13)   # short reach: manipulation dominates
    close_share: tuple[float, float] = (0.06, 0.09)
    lift_share: tuple[float, float] = (0.12, 0.17)
    move_share: tuple[float, float] = (0.22, 0.30)       # carry and rotate
    hold_share: tuple[float, float] = (0.10, 0.18)       # held still (drifting) in the air
    place_share: tuple[float, float] = (0.10, 0.14)
    release_share: tuple[float, float] = (0.08, 0.11)
    place_prob: float = 0.5                              # the rest end held, as DexYCB's clips do
    lift_m: tuple[float, float] = (0.12, 0.25)           # straight up from the table
    carry_m: tuple[float, float] = (0.12, 0.30)          # horizontal, in any direction
    carry_dz_m: float = 0.03                             # ± height change while carrying
    yaw_rad: tuple[float, float] = (0.5, 1.6)            # |turn about the vertical| while carrying
    tilt_rad: tuple[float, float] = (0.0, 0.6)           # about a horizontal axis (pouring-like)
    hold_drift_m: float = 0.02                           # largest drift while held in the air
    hold_turn_rad: float = 0.15                          # largest extra turn while held
    static_margin_m: float = 0.12                        # the never-moved object must err by more
    static_margin_rad: float = 1.2                       #   (… or by more than this; margins over 0.10 / 1.0)
    tries: int = 20                                      # draws until a plan passes its checks


@dataclass(frozen=True)
class StabilityV3:
    """Grasps that hold (synthhoi-v3): soft-finger pressing and the simulation-displacement gate."""

    press_depth_m: tuple[float, ...] = (0.002, 0.003, 0.004)  # pad penetration targets tried
    max_press_rad: float = 0.4        # extra flexion per finger at most
    max_depth_m: float = 0.0045       # exact depth any hand vertex may reach (eval counts > 5 mm)
    sd_frames: int = 8                # held frames simulated, as pipeline.yaml eval.sd_frames
    sd_frame_limit_m: float = 0.015   # every checked frame (free fall is 0.104 m)
    sd_mean_limit_m: float = 0.008    # their mean
    attempts: int = 8                 # grasps tried per object before the next object
    convex_threshold: float = 0.05    # CoACD settings of pipeline.yaml objects.convex
    convex_max_hulls: int = 16


@dataclass(frozen=True)
class SynthConfig:
    n: int = 4
    seed: int = 0
    difficulty: str = "medium"
    fps: float = 30.0
    width: int = 640
    height: int = 480
    fov_x_deg: float = 60.0           # a typical webcam: fx ≈ 554 px at 640 px (synthhoi-v1)
    fov_x_deg_range: tuple[float, float] = (57.0, 63.0)  # synthhoi-v2: drawn per sequence
    min_frames: int = 60
    max_frames: int = 150
    objects: tuple[str, ...] = ()     # empty: the whole catalogue
    side: str = "right"
    generator: str = DEFAULT_GENERATOR  # synthhoi-v1 | synthhoi-v2 | synthhoi-v3 | synthhoi-v4
    no_contact: bool = False          # the hand approaches to a few cm and retreats, never touching

    def __post_init__(self) -> None:
        if self.generator not in GENERATORS:
            raise ValueError(f"generator must be one of {', '.join(GENERATORS)}, got {self.generator!r}")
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
    def noise(self) -> NoiseLevels | NoiseLevelsV2:
        # synthhoi-v3 keeps v2's perception noise unchanged
        return (PRESETS if self.generator == "synthhoi-v1" else PRESETS_V2)[self.difficulty]
