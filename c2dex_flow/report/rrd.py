"""The 3-D scene over time as a rerun recording (`.rrd`; open it with `rerun scene.rrd`).

Entities (timeline `frame`, a sequence index; static entities have no time):

    world/camera                 Transform3D camera → world per frame
    world/camera/image           Pinhole (static) + the input frame (EncodedImage) per frame
    world/object                 Transform3D estimated object → world per frame
    world/object/mesh            Mesh3D in the object frame (static)
    world/human_hand             Mesh3D of the solved hand per frame (faces static)
    world/human_hand/keypoints   Points3D + world/human_hand/bones LineStrips3D
    world/robot_hand/spheres     Points3D with the collision spheres' radii per frame
    world/robot_hand/keypoints   Points3D + world/robot_hand/bones LineStrips3D
    world/contacts               Points3D of the frame's contact targets
    world/arm                    LineStrips3D: the robot arm carrying the hand (base, joints, hand
                                 base; where `arm_ik` was computed, the simulator's world)
    world/trajectory/truth       LineStrips3D of the true object's path (static)
    world/trajectory/<label>     LineStrips3D of each executed object path (static)
    world/executed_object        Transform3D of the executed object per frame; mesh below it
    plots/<name>/<label>         Scalars: the error curves (pos_err_cm, rot_err_deg, pen_mm)

Rerun's own log-time timeline and recording properties are disabled, so a recording holds
only what the scene says.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from c2dex_flow.io.poses import invert_pose

from .curves import ErrorCurves
from .scene import HAND_BONES, ReportScene

TIMELINE = "frame"
RGB = {"hand": (90, 200, 90), "robot": (40, 150, 230), "object": (240, 210, 40), "truth": (60, 60, 60),
       "executed": (210, 70, 210), "contact": (235, 40, 40)}


@dataclass(frozen=True)
class RecordingConfig:
    application_id: str = "c2dex_report"
    images: bool = True          # log the input frames under the camera


def _bones(points: np.ndarray, mask: np.ndarray) -> list[np.ndarray]:
    return [points[[a, b]] for a, b in HAND_BONES if mask[a] and mask[b]]


def write_recording(path: Path | str, scene: ReportScene, curves: ErrorCurves | None = None,
                    images: Iterable[bytes] | None = None, config: RecordingConfig = RecordingConfig()
                    ) -> Path:
    """Write the recording of `scene` to `path`. `images`: the encoded (JPEG or PNG) input
    frames in order, logged when `config.images`."""
    import rerun as rr

    path = Path(path)
    rec = rr.RecordingStream(config.application_id, recording_id=f"{scene.seq}/{scene.variant}",
                             send_properties=False)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    rec.save(str(path))
    try:
        _log_static(rr, rec, scene)
        frames = iter(images) if (images is not None and config.images) else None
        all_hand = np.ones(21, bool)
        cam_to_world = invert_pose(scene.camera.world_to_cam)  # all frames at once
        for t in range(scene.n_frames):
            rec.set_time(TIMELINE, sequence=t)
            c2w = cam_to_world[t]
            rec.log("world/camera", rr.Transform3D(translation=c2w[:3, 3], mat3x3=c2w[:3, :3]))
            if frames is not None:
                data = next(frames, None)
                if data is not None:
                    media = "image/png" if data[:4] == b"\x89PNG" else "image/jpeg"
                    rec.log("world/camera/image", rr.EncodedImage(contents=data, media_type=media))
            P = scene.object_poses[t]
            rec.log("world/object", rr.Transform3D(translation=P[:3, 3], mat3x3=P[:3, :3]))
            rec.log("world/human_hand", rr.Mesh3D.from_fields(vertex_positions=scene.hand_vertices[t]))
            kp = scene.hand_keypoints[t]
            rec.log("world/human_hand/keypoints", rr.Points3D(kp, radii=0.003, colors=RGB["hand"]))
            rec.log("world/human_hand/bones", rr.LineStrips3D(_bones(kp, all_hand), colors=RGB["hand"],
                                                              radii=0.0015))
            robot = scene.robot
            if robot.valid[t]:
                rec.log("world/robot_hand/spheres", rr.Points3D(robot.centres[t], radii=robot.radii,
                                                                colors=RGB["robot"]))
                rk = robot.keypoints[t]
                rec.log("world/robot_hand/keypoints", rr.Points3D(rk[robot.mask], radii=0.003,
                                                                  colors=RGB["robot"]))
                rec.log("world/robot_hand/bones", rr.LineStrips3D(_bones(rk, robot.mask), colors=RGB["robot"],
                                                                  radii=0.0015))
            else:
                rec.log("world/robot_hand", rr.Clear(recursive=True))
            if scene.arm_chain is not None:
                rec.log("world/arm", rr.LineStrips3D([scene.arm_chain[t]], colors=RGB["robot"], radii=0.01))
            rec.log("world/contacts", rr.Points3D(scene.contacts_at(t).reshape(-1, 3), radii=0.002,
                                                  colors=RGB["contact"]))
            if scene.executed_poses is not None:
                E = scene.executed_poses[t]
                if np.isfinite(E).all():
                    rec.log("world/executed_object", rr.Transform3D(translation=E[:3, 3], mat3x3=E[:3, :3]))
            if curves is not None:
                _log_scalars(rr, rec, curves, t)
        rec.flush()
    finally:
        rec.disconnect()
    return path


def _log_static(rr, rec, scene: ReportScene) -> None:
    c = scene.camera
    rec.log("world/camera/image", rr.Pinhole(image_from_camera=c.K, resolution=[c.width, c.height],
                                             camera_xyz=rr.ViewCoordinates.RDF), static=True)
    mesh = scene.object_mesh
    rec.log("world/object/mesh", rr.Mesh3D(vertex_positions=np.asarray(mesh.vertices, np.float32),
                                           triangle_indices=np.asarray(mesh.faces, np.uint32),
                                           albedo_factor=RGB["object"]), static=True)
    faces = np.asarray(scene.hand_faces, np.uint32)
    rec.log("world/human_hand", rr.Mesh3D.from_fields(triangle_indices=faces, albedo_factor=RGB["hand"]),
            static=True)
    paths = {}
    if scene.truth_poses is not None:
        paths["truth"] = scene.truth_poses[:, :3, 3]
    if scene.executed_poses is not None:
        paths[scene.executed_label or "executed"] = scene.executed_poses[:, :3, 3]
        rec.log("world/executed_object/mesh",
                rr.Mesh3D(vertex_positions=np.asarray(mesh.vertices, np.float32),
                          triangle_indices=np.asarray(mesh.faces, np.uint32),
                          albedo_factor=(*RGB["executed"], 110)), static=True)
    paths["estimate"] = scene.object_poses[:, :3, 3]
    for label, points in paths.items():
        finite = points[np.isfinite(points).all(1)]
        color = {"truth": RGB["truth"], "estimate": RGB["object"]}.get(label, RGB["executed"])
        rec.log(f"world/trajectory/{label}", rr.LineStrips3D([finite], colors=color, radii=0.001),
                static=True)


def _log_scalars(rr, rec, curves: ErrorCurves, t: int) -> None:
    for name, group, scale in (("pos_err_cm", curves.position_m, 100.0),
                               ("rot_err_deg", curves.rotation_rad, float(np.degrees(1.0))),
                               ("pen_mm", curves.penetration_m, 1000.0)):
        for c in group:
            v = float(c.values[t])
            if np.isfinite(v):
                rec.log(f"plots/{name}/{c.label.replace(' ', '_')}", rr.Scalars(scale * v))


def read_recording(path: Path | str) -> dict[str, set[int]]:
    """Entity path → the `frame` values logged there (an empty set for static-only entities),
    read back with the rerun SDK's reader (`rerun.chunk.RrdReader`)."""
    from rerun.chunk import RrdReader

    out: dict[str, set[int]] = {}
    for chunk in RrdReader(str(path)).stream().to_chunks():
        frames = out.setdefault(chunk.entity_path, set())
        if TIMELINE in chunk.timeline_names:
            batch = chunk.to_record_batch()
            frames.update(int(v) for v in batch.column(TIMELINE).to_pylist() if v is not None)
    return out
