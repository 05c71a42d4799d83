"""End-to-end execution metrics: the simulated object trajectory against the true one.

- ATE-position: mean over frames of ‖t_sim − t_gt‖ (m);
- ATE-rotation: mean over frames of the geodesic angle between R_sim and R_gt (rad,
  `metrics.pose.rotation_angle`);
- success at (τ_t, τ_R): the execution is complete and valid (every frame finite, no
  simulation instability, no early termination) and ATE-position ≤ τ_t and
  ATE-rotation ≤ τ_R. Relaxed (0.10 m, 1.00 rad), strict (0.10 m, 0.50 rad).

An incomplete or invalid execution is a failure and its ATEs are reported as NaN.

Manipulation, judged against the truth (a robot that never touches the object fails each):

- lifted: the executed object's peak rise against gravity (over its first pose) is at least
  half the true object's peak rise; NaN when the truth rises less than `MIN_TRUE_RISE`;
- carried %: of the truly held frames, the share in which the executed object is within 3 cm
  and 30° of the true one (ManipTrans' per-frame criterion);
- contact frames and peak force: frames with any hand–object contact, the largest total
  normal force (N);
- pre-grasp shift (cm): the largest displacement of the executed object from its first pose
  over the frames up to the grasp onset (the first truly held frame): did the approach knock it.

The `static` calibration row is the truth's first pose held for every frame, scored by these
same functions (`static_trajectory`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .pose import rotation_angle, translation_error

RELAXED = (0.10, 1.00)   # (m, rad)
STRICT = (0.10, 0.50)
CARRIED = (0.03, np.radians(30.0))   # (m, rad): ManipTrans' per-frame success criterion
LIFT_SHARE = 0.5         # lifted: the executed peak rise ≥ this share of the true one
MIN_TRUE_RISE = 0.02     # m: a truth that rises less than this is no lift (lifted is NaN)
CALIBRATION = ("static", "oracle")   # the calibration rows' method names (docs/metrics.md)
SUCCESS_COLUMNS = ("ate_pos_m", "ate_rot_rad", "success_relaxed", "success_strict")
MANIPULATION_COLUMNS = ("lifted", "carried_pct", "contact_frames", "peak_force_n", "pre_grasp_shift_cm")
EXECUTION_COLUMNS = SUCCESS_COLUMNS + MANIPULATION_COLUMNS   # an execution's row, everywhere


@dataclass(frozen=True)
class ExecutionMetrics:
    ate_pos_m: float
    ate_rot_rad: float
    success_relaxed: bool
    success_strict: bool
    valid: bool


def execution_errors(rot: np.ndarray, transl: np.ndarray, rot_gt: np.ndarray, transl_gt: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, (‖t_sim − t_gt‖ (T,) m, geodesic angle (T,) rad): the terms the ATEs average
    (NaN where the execution diverged)."""
    return (translation_error(np.asarray(transl, np.float64), np.asarray(transl_gt, np.float64)),
            rotation_angle(np.asarray(rot, np.float64), np.asarray(rot_gt, np.float64)))


def execution_metrics(rot: np.ndarray, transl: np.ndarray, rot_gt: np.ndarray, transl_gt: np.ndarray,
                      complete: bool = True) -> ExecutionMetrics:
    """Metrics of an executed object trajectory (T, 3, 3), (T, 3) against the truth; `complete`
    False (an early termination or a divergence) makes it a failure."""
    rot, transl = np.asarray(rot, np.float64), np.asarray(transl, np.float64)
    rot_gt, transl_gt = np.asarray(rot_gt, np.float64), np.asarray(transl_gt, np.float64)
    if rot.shape != rot_gt.shape or transl.shape != transl_gt.shape or len(transl) == 0:
        raise ValueError(f"execution metrics: shapes {rot.shape}/{transl.shape} against the truth's "
                         f"{rot_gt.shape}/{transl_gt.shape}")
    valid = bool(complete and np.isfinite(rot).all() and np.isfinite(transl).all())
    if not valid:
        return ExecutionMetrics(float("nan"), float("nan"), False, False, False)
    pos_t, ang_t = execution_errors(rot, transl, rot_gt, transl_gt)
    pos, ang = float(pos_t.mean()), float(ang_t.mean())
    return ExecutionMetrics(pos, ang, pos <= RELAXED[0] and ang <= RELAXED[1],
                            pos <= STRICT[0] and ang <= STRICT[1], True)


@dataclass(frozen=True)
class ManipulationMetrics:
    lifted: float               # 1.0 / 0.0; NaN where the truth does not lift
    peak_rise_m: float          # executed object, against gravity, over its first pose
    true_peak_rise_m: float
    carried_pct: float          # NaN where the truth has no held frame
    contact_frames: int
    peak_force_n: float
    pre_grasp_shift_cm: float   # NaN where the truth has no held frame


def static_trajectory(rot_gt: np.ndarray, transl_gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The null execution: the true first pose, (T, 3, 3) and (T, 3), as if never moved."""
    T = len(transl_gt)
    return (np.repeat(np.asarray(rot_gt, np.float64)[:1], T, axis=0),
            np.repeat(np.asarray(transl_gt, np.float64)[:1], T, axis=0))


def contact_load(force: np.ndarray | None, n_contacts: np.ndarray | None, n_frames: int) -> tuple[int, float]:
    """(contact frames, peak force N) of an execution: frames with any hand–object contact point
    (`n_contacts` (T,)), the largest total normal force (`force` (T,), NaN read as 0); None: none."""
    f = np.zeros(n_frames) if force is None else np.nan_to_num(np.asarray(force, np.float64))
    touching = np.zeros(n_frames, bool) if n_contacts is None else np.asarray(n_contacts) > 0
    return int(touching.sum()), float(f.max()) if len(f) else 0.0


def rise(transl: np.ndarray, gravity: np.ndarray) -> np.ndarray:
    """(T,) height over the first frame against `gravity` (any length), metres."""
    g = np.asarray(gravity, np.float64)
    g = g / np.linalg.norm(g)
    return -(np.asarray(transl, np.float64) - np.asarray(transl, np.float64)[0]) @ g


def manipulation_metrics(rot: np.ndarray, transl: np.ndarray, rot_gt: np.ndarray, transl_gt: np.ndarray,
                         gravity: np.ndarray, held: np.ndarray, force: np.ndarray | None = None,
                         n_contacts: np.ndarray | None = None) -> ManipulationMetrics:
    """Whether the executed object (T, 3, 3), (T, 3) was lifted, carried and knocked, against the
    truth, its gravity direction (3,) and its held frames (T,) bool (`metrics.contact.held_frames`);
    `force` (T,) is the total hand → object normal force and `n_contacts` (T,) the hand–object
    contact points (None: no contact, as for the static row). NaN frames (after a divergence)
    count as neither lifted nor carried."""
    transl, transl_gt = np.asarray(transl, np.float64), np.asarray(transl_gt, np.float64)
    held = np.asarray(held, bool)
    if held.shape != (len(transl_gt),) or transl.shape != transl_gt.shape:
        raise ValueError(f"manipulation metrics: {transl.shape} executed, {transl_gt.shape} true, "
                         f"{held.shape} held flags")
    true_peak = float(rise(transl_gt, gravity).max())
    executed_rise = rise(transl, gravity)
    peak = float(np.nanmax(executed_rise)) if np.isfinite(executed_rise).any() else float("nan")
    lifted = float("nan") if true_peak < MIN_TRUE_RISE else float(peak >= LIFT_SHARE * true_peak)
    pos, ang = execution_errors(rot, transl, rot_gt, transl_gt)
    with np.errstate(invalid="ignore"):
        carried = (pos <= CARRIED[0]) & (ang <= CARRIED[1])
    if held.any():
        carried_pct = float(100.0 * carried[held].mean())
        onset = int(np.argmax(held))
        shift = np.linalg.norm(transl[:onset + 1] - transl[0], axis=-1)
        pre_grasp = float(100.0 * np.nanmax(shift)) if np.isfinite(shift).any() else float("nan")
    else:
        carried_pct = pre_grasp = float("nan")
    frames, peak_force = contact_load(force, n_contacts, len(transl))
    return ManipulationMetrics(lifted, peak, true_peak, carried_pct, frames, peak_force, pre_grasp)
