"""Sequence reports (issue 11, docs/report.md).

Fast: the library on a hand-made scene (a box object, a box "hand", a robot hand posed by FK):
the overlay video decodes with OpenCV with the scene's frame count and size, the pictures load,
the rerun recording reads back with the SDK's reader (entities and frames), and index.html
embeds tables and links only files that exist.

What a report computes: the real pipeline.yaml's graph with stand-in tasks — the report never
trains the residual RL, and shows it where it was trained.

End to end: `c2dex report --seq` on one short SynthHOI sequence of the real pipeline, before and
after the RL was trained.
"""

from __future__ import annotations

import csv
import json
import re
from urllib.parse import unquote

import cv2
import numpy as np
import pytest
import trimesh
import yaml
from conftest import ROOT, c2dex_project, fixture_project

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.geometry.camera import intrinsics_from_fov, look_at
from c2dex_flow.io.hoi import CameraTrack
from c2dex_flow.metrics.contact import penetration, penetration_depth
from c2dex_flow.metrics.execution import execution_errors, execution_metrics
from c2dex_flow.report.curves import (
    Curve,
    ErrorCurves,
    contact_frequency,
    hand_penetration,
    object_errors,
    physics_of,
)
from c2dex_flow.report.html import SequenceEntry, write_index
from c2dex_flow.report.overlay import write_overlay
from c2dex_flow.report.plots import contact_heatmap, error_plots, physics_timeline
from c2dex_flow.report.rrd import read_recording, write_recording
from c2dex_flow.report.scene import ReportScene, robot_track
from c2dex_flow.robot import load_robot_hand
from c2dex_flow.sim.replay import Executed
from c2dex_flow.sim.scene import FINGERS

T, W, H = 6, 160, 120


def _scene() -> ReportScene:
    box = trimesh.creation.box((0.08, 0.08, 0.08))
    obj = np.tile(np.eye(4), (T, 1, 1))
    obj[:, 0, 3] = np.linspace(0.0, 0.03, T)
    K = intrinsics_from_fov(W, H, 60.0)
    cam = CameraTrack(K, np.tile(look_at(np.array([0.0, -0.6, 0.2]), np.zeros(3)), (T, 1, 1)), W, H)
    hand_box = trimesh.creation.box((0.03, 0.03, 0.03))
    hand = np.stack([np.asarray(hand_box.vertices) + [0.05, 0.0, 0.02 - 0.004 * t] for t in range(T)])
    robot = load_robot_hand("inspire", side="right")
    q = np.zeros((T, len(robot.joint_names)))
    wrist = np.tile([-0.05, 0.0, 0.05], (T, 1))
    rt = robot_track(robot, q, np.tile(np.eye(3), (T, 1, 1)), wrist, "retargeted")
    kp = np.zeros((T, 21, 3)) + hand[:, :1]
    frames = np.repeat(np.arange(T), 4)
    points = np.asarray(box.vertices)[np.tile(np.arange(4), T)] + obj[frames, :3, 3]
    executed = obj.copy()
    executed[:, 2, 3] -= np.linspace(0, 0.02, T)
    return ReportScene("s0", "full", 10.0, cam, box, obj, hand, np.asarray(hand_box.faces), kp, rt,
                       frames, points, executed_poses=executed, executed_label="replay",
                       truth_poses=obj, truth_mesh=box)


def test_penetration_and_execution_terms_are_the_metrics_terms():
    sdf = np.array([[0.01, -0.002, 0.003], [0.02, 0.01, 0.0], [-0.007, -0.001, 0.5]])
    assert np.allclose(penetration_depth(sdf), [0.002, 0.0, 0.007])
    assert penetration(sdf)[0] == pytest.approx(penetration_depth(sdf).max())
    rng = np.random.default_rng(0)
    rot = np.tile(np.eye(3), (5, 1, 1))
    tr, gt = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    pos, ang = execution_errors(rot, tr, rot, gt)
    assert execution_metrics(rot, tr, rot, gt).ate_pos_m == pytest.approx(pos.mean()) and not ang.any()


def test_report_library_writes_video_pictures_and_recording(tmp_path):
    scene = _scene()
    frames = [np.full((H, W, 3), 40 * t, np.uint8) for t in range(T)]
    paths = {"mp4v": tmp_path / "overlay.mp4", "VP80": tmp_path / "overlay.webm"}
    assert write_overlay(paths, frames, scene) == T
    for path in paths.values():
        cap = cv2.VideoCapture(str(path))
        assert cap.isOpened()
        got = []
        while True:
            ok, image = cap.read()
            if not ok:
                break
            got.append(image)
        cap.release()
        assert len(got) == T and got[0].shape == (H, W, 3)
    with pytest.raises(ValueError, match="input frames"):
        write_overlay({"mp4v": tmp_path / "short.mp4"}, frames[:-1], scene)

    model = ObjectModel.from_trimesh(scene.object_mesh, name="box")
    depth = hand_penetration(model, scene.object_poses, scene.hand_vertices)
    assert depth.shape == (T,) and depth[-1] > depth[0] >= 0.0   # the box hand sinks into the object
    pos, rot = object_errors({"replay": scene.executed_poses}, scene.truth_poses)
    assert np.allclose(pos[0].values, np.linspace(0, 0.02, T)) and np.allclose(rot[0].values, 0, atol=1e-6)
    curves = ErrorCurves(pos, rot, [Curve("human hand", depth)])
    assert curves.summary()["pen_max_m.human hand"] == pytest.approx(depth.max())
    freq = contact_frequency(scene.object_mesh.vertices, scene.contacts_canonical(), scene.contact_frame, T)
    assert np.allclose(freq[:4], 1.0) and np.allclose(freq[4:], 0.0)
    contact_heatmap(tmp_path / "contacts.png", scene.object_mesh.vertices, freq, "s0")
    error_plots(tmp_path / "errors.png", curves, "s0")
    for name in ("contacts.png", "errors.png"):
        image = cv2.imread(str(tmp_path / name))
        assert image is not None and image.shape[0] > 100

    rrd = write_recording(tmp_path / "scene.rrd", scene, curves,
                          [cv2.imencode(".jpg", f)[1].tobytes() for f in frames])
    assert rrd.read_bytes()[:4] == b"RRF2"
    entities = read_recording(rrd)
    for entity in ("/world/human_hand", "/world/robot_hand/spheres", "/world/object", "/world/contacts",
                   "/world/camera/image", "/world/executed_object", "/plots/pos_err_cm/replay"):
        assert entities.get(entity) == set(range(T)), entity
    for entity in ("/world/object/mesh", "/world/trajectory/truth", "/world/trajectory/replay"):
        assert entity in entities


def _execution(height: np.ndarray, tip: np.ndarray) -> Executed:
    n = len(height)
    transl = np.zeros((n, 3))
    transl[:, 1] = height                       # gravity is −y in this world
    eye = np.tile(np.eye(3), (n, 1, 1))
    return Executed(eye, transl, np.zeros((n, 6)), eye, np.zeros((n, 3)), tip.sum(axis=1),
                    (tip > 0).sum(axis=1), tip)


def test_physics_timeline_shows_rise_forces_and_contacts(tmp_path):
    """The timeline's numbers are the metric's rise and the recorded forces: a carried execution
    rises with the truth and its thumb and index carry force over the held frames; one that never
    touches stays at 0 with no force."""
    n = 40
    truth_h = np.concatenate([np.zeros(10), np.linspace(0, 0.15, 15), np.full(15, 0.15)])
    truth = np.tile(np.eye(4), (n, 1, 1))
    truth[:, 1, 3] = truth_h
    held = np.arange(n) >= 10
    tip = np.zeros((n, 5))
    tip[held, 0], tip[held, 1] = 4.0, 3.0
    executed = {"rl": _execution(truth_h - 0.01 * held, tip),
                "replay": _execution(np.zeros(n), np.zeros((n, 5)))}
    physics = physics_of(executed, np.array([0.0, -2.0, 0.0]), FINGERS, truth, held)
    assert np.allclose(physics.true_rise, truth_h) and np.allclose(physics.rise["replay"], 0.0)
    summary = physics.summary()
    assert summary["peak_rise_m.rl"] == pytest.approx(0.14)
    assert summary["peak_force_n.rl"] == pytest.approx(7.0)
    assert summary["tip_frames.thumb.rl"] == 30 and summary["tip_frames.middle.rl"] == 0
    assert summary["contact_frames.replay"] == 0 and summary["peak_force_n.replay"] == 0.0
    image = cv2.imread(str(physics_timeline(tmp_path / "physics.png", physics, "s0")))
    assert image is not None and image.shape[0] > 300
    blind = physics_of(executed, None, FINGERS)       # no gravity known: no rise, forces still drawn
    assert not blind.rise and blind.true_rise is None
    assert cv2.imread(str(physics_timeline(tmp_path / "blind.png", blind, "s0"))) is not None


def _links(page: str) -> list[str]:
    return [unquote(m) for m in re.findall(r"(?:href|src)='([^'#]+)'", page)]


def test_index_embeds_tables_and_links_existing_files(tmp_path):
    results = tmp_path / "results" / "synth"
    folder = results / "report" / "s0_full"
    folder.mkdir(parents=True)
    for name in ("overlay.mp4", "overlay.webm", "contacts.png", "errors.png", "scene.rrd"):
        (folder / name).write_bytes(b"x")
    (results / "table_retarget.md").write_text("Table III: retargeting.\n\n| method | n | E_prec |\n"
                                               "|---|---:|---:|\n| c2dex | 3 | 1.25 |\n")
    with (results / "rl_success.csv").open("w", newline="") as f:
        csv.writer(f).writerows([["seq", "method", "stage"], ["s0", "c2dex", "rl"], ["s0", "static", "rl"]])
    index = write_index(results, "synth", [SequenceEntry("s0", "full", folder, {"ate_pos_m.rl": 0.05})])
    page = index.read_text()
    assert "<td>1.25</td>" in page and "Table III: retargeting." in page and "<td>rl</td>" in page
    # the calibration row is set apart, the method row is not
    assert "<tr class='calibration'><td>s0</td><td>static</td>" in page
    assert "<tr><td>s0</td><td>c2dex</td>" in page
    assert "not made yet (make table-hoi)" in page            # a table that does not exist yet
    links = _links(page)
    assert "report/s0_full/scene.rrd" in links and "report/s0_full/overlay.webm" in links
    for link in links:
        assert not link.startswith(("/", "http")) and (results / link).is_file(), link


STAND_IN = '''"""Stand-ins for the pipeline's tasks: each logs that it ran and writes its exports."""

import json
import os

EXPORTS = {exports!r}


def _run(ctx):
    line = f"{{ctx.task}} {{ctx.seq or '*'}} {{os.getpid()}}\\n".encode()
    fd = os.open(ctx.root / "compute.log", os.O_WRONLY | os.O_APPEND | os.O_CREAT)
    os.write(fd, line)
    os.close(fd)
    for name in EXPORTS[ctx.task]:
        ctx.out.path(name).write_text("{{}}")
    if ctx.task == "report":
        ctx.out.write_json("summary.json", {{"rl_shown": ctx.has_input("rl_refine")}})
'''


def _stand_in_project(root):
    """The real pipeline.yaml (tasks, scopes, inputs, optional and if-computed inputs, params) with
    every task a stand-in, over three one-number sequences."""
    pipeline = yaml.safe_load((ROOT / "pipeline.yaml").read_text())
    pipeline["datasets"] = {"toy": {"adapter": "toy", "root": "data"}}
    pipeline["defaults"]["dataset"] = "toy"
    for name, task in pipeline["tasks"].items():
        task["fn"] = f"tasks/known.py:{name}"
    known = STAND_IN.format(exports={n: list(t.get("export", {})) for n, t in pipeline["tasks"].items()})
    known += "".join(f"\n\ndef {name}(ctx):\n    _run(ctx)\n" for name in pipeline["tasks"])
    return fixture_project(root, [], known, pipeline)


def test_a_report_never_trains_the_rl_and_shows_it_where_trained(tmp_path):
    project = _stand_in_project(tmp_path)
    run = project.c2dex("report", "-j", "2")
    assert " 0 failed, 0 skipped" in run.stdout
    ran = project.computed()
    assert ran["report"] == 3 and ran["replay"] == 3 and "rl_refine" not in ran
    assert not (project.root / "cache/objects/rl_refine").exists()
    summary = project.root / "results/toy/report/s01_full/summary.json"
    assert json.loads(summary.read_text()) == {"rl_shown": False}
    status = project.c2dex("status", "reports").stdout
    assert "report reads rl_refine if computed (never computes it): 0 of 3 computed" in status

    project.c2dex("run", "rl", "--seq", "s01")
    # the refinement and its planning scene's object (the perceived mesh's convex parts)
    assert project.computed() == {"object_convex": 1, "rl_refine": 1}
    assert "1 of 3 computed" in project.c2dex("status", "reports").stdout
    project.c2dex("report")                       # only the report that can show it now changes
    assert project.computed() == {"report": 1}
    assert json.loads(summary.read_text()) == {"rl_shown": True}
    other = project.root / "results/toy/report/s02_full/summary.json"
    assert json.loads(other.read_text()) == {"rl_shown": False}


SHORT = ["--set", "hoi.iterations=20", "--set", "retarget.solve.iterations=30",
         "--set", "retarget.init.iterations=20", "--set", "retarget.init.coarse_iterations=20",
         "--set", "sim.ppo.iterations=2", "--set", "sim.ppo.steps_per_env=8",
         "--set", "sim.env.num_envs=4", "--set", "sim.ppo.mini_batches=2", "--set", "sim.refine=ppo"]
FILES = ("overlay.mp4", "overlay.webm", "contacts.png", "errors.png", "physics.png", "scene.rrd",
         "summary.json")


@pytest.mark.slow
def test_c2dex_report_writes_every_file_for_one_sequence(tmp_path):
    from c2dex_flow.synth.config import SynthConfig
    from c2dex_flow.synth.generate import generate_sequence

    generate_sequence(tmp_path / "synth", 0, SynthConfig(n=1, seed=5, min_frames=30, max_frames=30,
                                                         objects=("005_tomato_soup_can",)))
    project = c2dex_project(tmp_path, tmp_path / "synth")
    folder = tmp_path / "results/synth/report/seq_0000_full"
    # a fresh cache: the report replays, never trains; it says so
    run = project.c2dex("report", "--seq", "seq_0000", "-j", "2", *SHORT, timeout=900)
    assert " 0 failed, 0 skipped" in run.stdout and not (tmp_path / "cache/objects/rl_refine").exists()
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["robot"] == "replay" and summary["stage.rl"] == "not computed"
    assert summary["stage.replay"] == "shown" and "ate_pos_m.rl" not in summary

    project.c2dex("run", "rl-eval", "-j", "2", *SHORT, timeout=900)   # the RL, and a table for the index
    run = project.c2dex("report", "--seq", "seq_0000", "-j", "2", *SHORT, timeout=900)
    assert str(folder) in run.stdout.splitlines() and " 0 failed, 0 skipped" in run.stdout
    for name in FILES:
        assert (folder / name).is_file() and (folder / name).stat().st_size > 0, name
    cap = cv2.VideoCapture(str(folder / "overlay.mp4"))
    n = 0
    while True:
        ok, image = cap.read()
        if not ok:
            break
        assert image.shape == (480, 640, 3)
        n += 1
    cap.release()
    assert n == 30                                            # the sequence's frames
    for name in ("contacts.png", "errors.png", "physics.png"):
        assert cv2.imread(str(folder / name)) is not None
    entities = read_recording(folder / "scene.rrd")
    assert entities["/world/human_hand"] == set(range(30)) and entities["/world/robot_hand/spheres"]
    assert "/world/trajectory/truth" in entities and "/world/trajectory/rl" in entities
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["robot"] == "rl" and summary["frames"] == 30 and "ate_pos_m.rl" in summary
    assert summary["stage.rl"] == "shown"
    assert "lifted.rl" in summary and "carried_pct.replay" in summary
    assert summary["peak_force_n.rl"] >= 0.0 and "tip_frames.thumb.replay" in summary
    assert set(summary["onset_gap_mm"]) == {"thumb", "index", "middle", "ring", "little"}   # the plan's pads
    assert "opposition" in summary
    page = (tmp_path / "results/synth/index.html").read_text()
    assert "<td>seq_0000</td>" in page                        # rl_success.csv, embedded
    for link in _links(page):
        assert (tmp_path / "results/synth" / link).is_file(), link
