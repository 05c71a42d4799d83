"""Configurations of keypoint retargeting and of the contact-interaction-preserving solve."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class InitConfig:
    """`retarget_init`: keypoint retargeting, all frames in one batch.

    Minimises Σ_k w_k ‖robot keypoint k − human keypoint k‖² (tips weighted `tip_weight`)
    over joints (sigmoid-parameterised inside their limits) and the wrist pose (a rotation
    offset from the hand frame of the human keypoints, and a translation). `solver="lm"`:
    batched Levenberg–Marquardt per frame (`iterations` steps), then `smooth_iterations`
    Adam steps that add `smooth` · Σ_t ‖x_t − x_{t−1}‖²; `solver="adam"`: `iterations` Adam
    steps on both. Temporal warm start: a first pass on every `stride`-th frame
    (`coarse_iterations`), interpolated to all frames, starts the full pass.
    """

    solver: str = "lm"
    iterations: int = 4
    coarse_iterations: int = 8
    smooth_iterations: int = 0
    stride: int = 4
    prior: float = 1e-6          # LM: weak pull toward the start (m² per rad²)
    lr: float = 0.05
    transl_scale: float = 0.05   # the translation is `transl_scale` × its parameter (m)
    tip_weight: float = 4.0
    smooth: float = 0.1          # per frame pair, on joints (rad²) and wrist (rad², (m/0.05)²)


@dataclass(frozen=True)
class SolveConfig:
    """`retarget_solve`, the paper's objective (Sec. III-B); weights are the paper's.

    L = λ_contact L_contact + λ_Lap L_Lap + λ_pene L_pene + λ_smooth L_smooth, each a mean
    over frames of per-frame sums of squared metres (radians for the joint smoothness).
    `use_lap=False` is the "w/o Lap" ablation, `use_contact=False` "w/o CPL".
    """

    iterations: int = 3000
    lr: float = 0.02
    lr_final: float = 0.002       # exponential decay to this learning rate at the last step
    transl_scale: float = 0.05    # translation step scale (m per unit parameter)
    lambda_contact: float = 2e4
    lambda_lap: float = 500.0
    lambda_pene: float = 1e5
    lambda_self: float = 1e5      # self-collision, same scale as the object penetration
    lambda_smooth: float = 1.0
    n_object_points: int = 100    # N_o canonical surface points in the interaction mesh
    object_seed: int = 42
    pene_margin: float = 0.0      # m; spheres closer than this to the surface count as inside
    # for execution (issue 20; 0 in the paper's method): before the first active contact and after
    # the last, the margin rises by `approach_clearance` (m), reached `approach_frames` frames away
    # (`solve.approach_margin`), so the hand comes in and leaves without touching the object
    approach_clearance: float = 0.01
    approach_frames: int = 5
    near_band: float = 0.02       # m: spheres farther than this from the object skip the SDF …
    refresh_every: int = 10       # … re-selected every so many iterations (0: every sphere always)
    use_lap: bool = True          # False: "w/o Lap"
    use_contact: bool = True      # False: "w/o CPL"
    pad_weight: float = 1.0
    # for execution (issue 20; off in the paper's method): the robot's palm pad pulled to the
    # human palm's stable contacts with weight `lambda_palm`; with `palm_surface`, in those
    # frames the active fingers' pads are asked onto the object's surface (φ = 0) instead of
    # onto the human's points, so that the palm can close on the object
    lambda_palm: float = 0.0
    palm_surface: bool = False

    def __post_init__(self) -> None:
        if not (self.approach_clearance >= 0 and self.approach_frames >= 1):   # (NaN refused too)
            raise ValueError("retarget.solve needs approach_clearance >= 0 and approach_frames >= 1, got "
                             f"{self.approach_clearance} and {self.approach_frames}")
        if self.palm_surface and self.lambda_palm <= 0:
            raise ValueError("retarget.solve.palm_surface needs lambda_palm > 0 (the palm frames are "
                             f"where the palm pad has targets), got lambda_palm={self.lambda_palm}")
