"""The ground truth of one synthhoi-v3 sequence: object path, a grasp that holds, the motion.

Order: the object's path (`motion_v3.plan_object_motion`), then grasps until one, pressed
into the surface (`stability.press`), holds the object at the planned held poses; then the
hand's motion with v2's within-hold slip / finger motion / regrasp, accepted only where the
true hand still holds the object at the held frames the evaluation simulates. A grasp that
fails is replaced by a new one (a new placement); after `StabilityV3.attempts` the next
object of the list is used, as v1/v2 do for grasps that fail their checks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import trimesh

from ..geometry import ObjectModel
from ..runtime import torch_threads
from .config import HoldV2, MotionV3, StabilityV3
from .grasp import Grasp, synthesize_grasp
from .hand_geometry import hand_vertices, penetration_fn
from .motion import Motion, script_motion_v2
from .motion_v3 import ObjectPlan, hand_motion, plan_object_motion
from .objects import CATALOG, object_mesh
from .stability import DOWN, HoldJudge, catalogue_parts, holding_grasp

MOTION_V3 = MotionV3()
STABILITY_V3 = StabilityV3()
REPLAN_EVERY = 3   # failed grasps after which the object path is drawn again
HOLD_ROOM = 0.0005  # m
TABLE_DEPTH = 0.002  # m: the hand never goes deeper into the table (the GT sanity rule of v1/v2)


@dataclass
class TruthV3:
    obj_name: str
    mesh: trimesh.Trimesh
    model: ObjectModel
    grasp: Grasp
    motion: Motion
    extra: dict          # meta.json additions: "hold", "motion", "stability"


def _relative_depth(depth_fn, offset: float):
    """v2's depth gate for a pressed grasp: object depth counted beyond `offset` (so that the
    gate's 1.8 mm becomes "the pressed grasp's depth + HOLD_ROOM"), table depth as it is."""

    def depth(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
        obj, table = depth_fn(motion)
        return np.maximum(0.0, obj - offset), table
    return depth


def _motion(hand, shape, mesh, model, grasp: Grasp, plan: ObjectPlan, wrist, fps, rng, hold: HoldV2,
            judge: HoldJudge) -> tuple[Motion, dict, np.ndarray, np.ndarray] | None:
    """The hand's motion with v2's hold perturbations, gated by depth and by the SD test;
    (motion, hold info, SD frames, SDs) or None if even the rigid hold lets go."""
    record: dict = {}

    def accept(motion: Motion, trial) -> bool:
        verts, _ = hand_vertices(hand, shape, motion)
        extra = () if trial.regrasp_window is None else (sum(trial.regrasp_window) // 2,)
        frames = judge.frames(motion.held, extra)
        sds = judge.motion(verts, motion.object_poses, frames)
        record.update(motion=motion, frames=frames, sds=sds)
        return judge.holds(sds)

    def script(grasp, wrist, rest, n_frames, fps, rng, open_pose):
        return hand_motion(plan, grasp, wrist, fps, rng, open_pose)

    depth_fn = penetration_fn(hand, shape, mesh, model)
    # the hold may press up to HOLD_ROOM deeper than the pressed grasp (v2's finger motion closes too)
    offset = max(0.0, grasp.max_penetration + HOLD_ROOM - hold.max_penetration)
    motion, info = script_motion_v2(grasp, wrist, plan.object_poses[0], len(plan.held), fps, rng,
                                    CATALOG[model.name].kind, mesh.bounds, hold,
                                    _relative_depth(depth_fn, offset), script=script, accept=accept)
    if record.get("motion") is not motion and not accept(motion, _RIGID):
        return None  # v2 fell back to the rigid hold without testing it, and it lets go
    if not judge.holds(record["sds"]):
        return None
    obj, table = depth_fn(motion)
    info["max_penetration_m"] = float(obj.max())  # the true depth, not the gate's
    # where no open pre-shape kept out of the object (v2 then approaches with the grasp's own
    # pose), the approach can sweep through it: such a grasp is replaced, not kept
    if obj.max() > judge.cfg.max_depth_m + HOLD_ROOM or table.max() > TABLE_DEPTH:
        return None
    return motion, info, record["frames"], record["sds"]


@dataclass(frozen=True)
class _Rigid:
    """Stands for v2's HoldPlan of the rigid fallback (no regrasp) in `accept`."""

    regrasp_window: tuple[int, int] | None = None


_RIGID = _Rigid()


def carries(hand, shape: torch.Tensor, motion: Motion, model: ObjectModel, parts: list[trimesh.Trimesh],
            fps: float) -> dict:
    """synthhoi-v4's check: the true hand's pieces, welded to the motion and squeezed
    (`sim/human.py` with the pipeline's default `sim.scene` and `sim.human`), in the execution
    physics; {"ok": lifted and relaxed success, and the numbers}. The evaluation's own metrics
    judge it, against the motion's object poses."""
    from ..metrics.contact import held_frames
    from ..metrics.execution import execution_metrics, manipulation_metrics
    from ..sim.human import human_execution
    from ..sim.scene import SceneConfig

    verts, _ = hand_vertices(hand, shape, motion)
    held = held_frames(motion.object_poses, np.asarray(motion.held, bool))
    with torch_threads(1):
        rep = human_execution(verts, hand.weights.detach().cpu().numpy(), parts, motion.object_poses,
                              held, model.sdf, DOWN, fps, SceneConfig(), model.name)
    R, t = motion.object_poses[:, :3, :3], motion.object_poses[:, :3, 3]
    success = execution_metrics(rep.obj_rot, rep.obj_transl, R, t, rep.valid)
    manip = manipulation_metrics(rep.obj_rot, rep.obj_transl, R, t, DOWN, held, rep.force, rep.n_contacts)
    lifted = bool(manip.lifted == 1.0)
    relaxed = bool(success.success_relaxed == 1.0)
    return {"ok": lifted and relaxed, "lifted": lifted, "success_relaxed": relaxed,
            "carried_pct": round(float(manip.carried_pct), 2),
            "peak_force_n": round(float(manip.peak_force_n), 2)}


def make_truth_v3(hand, shape: torch.Tensor, obj_name: str, objects: tuple[str, ...], wrist: np.ndarray,
                  rest: np.ndarray, n_frames: int, fps: float, hold: HoldV2,
                  rng: np.random.Generator, carry: bool = False) -> TruthV3:
    """Object, holding grasp and motion of one v3 sequence (raises RuntimeError if no object
    of `objects` gets a grasp that holds); `carry` (synthhoi-v4): also one that `carries`."""
    cfg = STABILITY_V3
    for _ in range(len(objects)):
        mesh = object_mesh(obj_name)
        model = ObjectModel.from_trimesh(mesh, name=obj_name)
        judge = None  # built after the first touching grasp: CoACD is the slow part
        plan = plan_object_motion(rest, n_frames, fps, MOTION_V3, rng, mesh.vertices)
        for attempt in range(1, cfg.attempts + 1):
            if attempt > 1 and (attempt - 1) % REPLAN_EVERY == 0:
                plan = plan_object_motion(rest, n_frames, fps, MOTION_V3, rng, mesh.vertices)
            try:
                with torch_threads(1):  # bit-for-bit determinism of the grasp optimisation
                    grasp = synthesize_grasp(hand, shape, obj_name, model, rng)
            except RuntimeError:  # no touching grasp of this object at all
                break
            judge = judge or HoldJudge(hand, shape, catalogue_parts(obj_name, cfg), cfg)
            probe = plan.object_poses[judge.frames(plan.held)]
            held = holding_grasp(hand, shape, mesh, grasp, judge, probe)
            if held is None:
                continue
            pressed, _, press_depth = held
            out = _motion(hand, shape, mesh, model, pressed, plan, wrist, fps, rng, hold, judge)
            if out is None:
                continue
            motion, info, frames, sds = out
            carried = carries(hand, shape, motion, model, judge.parts, fps) if carry else None
            if carried is not None and not carried["ok"]:
                continue
            stability = {"sd_m": sds, "sd_frames": frames, "sd_mean_m": float(np.mean(sds)),
                         "sd_max_m": float(np.max(sds)), "press_depth_m": press_depth, "attempts": attempt,
                         "frame": "world (table), gravity -z", "sd_frame_limit_m": cfg.sd_frame_limit_m,
                         "sd_mean_limit_m": cfg.sd_mean_limit_m}
            if carried is not None:
                stability["carry"] = carried
            return TruthV3(obj_name, mesh, model, pressed, motion,
                           {"hold": info, "motion": plan.info, "stability": stability})
        obj_name = objects[(objects.index(obj_name) + 1) % len(objects)]
    raise RuntimeError(f"no object of {', '.join(objects)} got a grasp that holds it"
                       + (" and carries it" if carry else ""))
