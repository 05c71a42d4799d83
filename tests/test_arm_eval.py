"""`arm_eval` (issue 25, tasks/arm.py): results/<dataset>/arm_success.csv from real `arm_ik`
artifacts (a reachable and an unreachable arm trajectory solved by the IK) and the `metrics`
tables of `arm_replay` and the floating-wrist `replay`: its columns, one row per sequence and
method, the IK's worst errors, the two executions' outcomes side by side."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from arm_scenes import arm_result
from conftest import ROOT

from c2dex_flow.flow import plugins
from c2dex_flow.flow.context import Artifact, ArtifactWriter, ParamView, TaskContext
from c2dex_flow.flow.hashing import file_sha256
from c2dex_flow.io.arm_traj import ArmJointTrajectory, write_arm_traj
from c2dex_flow.metrics.execution import EXECUTION_COLUMNS

COLUMNS = ["seq", "method", "executable", "pos_err_max_mm", "rot_err_max_deg", "lifted", "success_relaxed",
           "success_strict", "replay_lifted", "replay_success_relaxed", "replay_success_strict"]
FPS = 30.0


def _published(folder: Path, out: ArtifactWriter) -> Artifact:
    files = {p.name: {"sha256": file_sha256(p)} for p in folder.iterdir() if p.is_file()}
    return Artifact(folder, {"files": files, "info": dict(out.info)})


def _arm_ik(folder: Path, reachable: bool, method: str) -> tuple[Artifact, object]:
    arm, result = arm_result(12, FPS, reachable)
    out = ArtifactWriter(folder, {})
    write_arm_traj(out, ArmJointTrajectory("g1", "right", arm.joint_names, result.q, FPS, result.executable),
                   result)
    out.info.update({"executable": result.executable, "method": method})
    return _published(folder, out), result


def _metrics(folder: Path, stage: str, method: str, lifted: float, relaxed: float, strict: float) -> Artifact:
    out = ArtifactWriter(folder, {})
    row = dict.fromkeys(EXECUTION_COLUMNS, 0.0) | {"lifted": lifted, "success_relaxed": relaxed,
                                                   "success_strict": strict}
    out.write_table("metrics", {"stage": [stage], "method": [method], "generator": ["test"],
                                **{k: np.array([row[k]]) for k in EXECUTION_COLUMNS}})
    return _published(folder, out)


def test_arm_success_csv(tmp_path):
    arm_eval = plugins.load_function("c2dex_tasks", ROOT / "tasks", ROOT / "tasks" / "arm.py", "arm_eval")
    ik, sim, rep, results = {}, {}, {}, {}
    cases = {"full/s00": (True, "c2dex", (1.0, 1.0, 0.0), (1.0, 1.0, 1.0)),
             "full/s01": (False, "c2dex", (0.0, 0.0, 0.0), (float("nan"), 0.0, 0.0)),
             "dexpilot/s00": (True, "dexpilot", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))}
    for i, (label, (reach, method, arm_out, rep_out)) in enumerate(cases.items()):
        ik[label], results[label] = _arm_ik(tmp_path / f"ik{i}", reach, method)
        sim[label] = _metrics(tmp_path / f"sim{i}", "arm_replay", method, *arm_out)
        rep[label] = _metrics(tmp_path / f"rep{i}", "replay", method, *rep_out)
    ctx = TaskContext("arm_eval", "d", None, None, ParamView("arm_eval", {}),
                      ArtifactWriter(tmp_path / "out", {}), {"arm_ik": ik, "arm_replay": sim, "replay": rep},
                      variants=("full", "dexpilot"))
    arm_eval(ctx)
    with open(tmp_path / "out" / "arm_success.csv") as f:
        reader = csv.DictReader(f)
        rows = {(r["seq"], r["method"]): r for r in reader}
        assert reader.fieldnames == COLUMNS
    assert sorted(rows) == [("s00", "c2dex"), ("s00", "dexpilot"), ("s01", "c2dex")]
    good, bad = rows[("s00", "c2dex")], rows[("s01", "c2dex")]
    assert results["full/s00"].executable and not results["full/s01"].executable
    assert (good["executable"], bad["executable"]) == ("1", "0")
    assert float(good["pos_err_max_mm"]) < 1.0 and float(bad["pos_err_max_mm"]) > 1000.0     # 2 m off
    worst = 1000 * results["full/s01"].pos_err.max()
    np.testing.assert_allclose(float(bad["pos_err_max_mm"]), worst, atol=1e-3)
    np.testing.assert_allclose(float(good["rot_err_max_deg"]), results["full/s00"].rot_err_deg.max(),
                               atol=1e-3)
    assert [good[k] for k in COLUMNS[5:]] == ["1", "1", "0", "1", "1", "1"]
    assert [bad[k] for k in COLUMNS[5:]] == ["0", "0", "0", "", "0", "0"]      # NaN lifted: empty
    assert rows[("s00", "dexpilot")]["replay_lifted"] == "1"
    assert ctx.out.info == {"sequences": 3, "executable": 2}


def test_arm_tracking_plot_draws_what_was_computed(tmp_path):
    import cv2

    from c2dex_flow.io.arm_traj import read_arm_ik
    from c2dex_flow.report.plots import arm_tracking_plot

    art, result = _arm_ik(tmp_path / "ik", False, "c2dex")
    ik = read_arm_ik(art)
    np.testing.assert_array_equal(ik["ok"], result.ok)
    sim = {"base_pos_err_mm": np.linspace(0, 12, 12), "base_rot_err_deg": np.linspace(0, 3, 12)}
    images = {}
    for name, args in {"both": (ik, sim), "ik": (ik, None), "none": (None, None)}.items():
        path = arm_tracking_plot(tmp_path / f"{name}.png", FPS, *args, name)
        images[name] = cv2.imread(str(path))
        assert images[name] is not None and images[name].shape[:2] == (500, 800)
    assert not np.array_equal(images["both"], images["ik"])     # the simulated curve is drawn
    assert not np.array_equal(images["ik"], images["none"])


def test_a_malformed_arm_trajectory_is_a_one_line_error_naming_the_file(tmp_path):
    import pytest

    from c2dex_flow.io.arm_traj import read_arm_traj
    from c2dex_flow.io.errors import FormatError

    good, _ = _arm_ik(tmp_path / "good", True, "c2dex")
    assert read_arm_traj(good).joint_names[0] == "right_shoulder_pitch_joint"
    cases = {"schema": ({"frame": np.arange(3), "right_elbow_joint": np.zeros(3)}, {"schema": "other/1"}),
             "columns": ({"frame": np.arange(3)}, {"schema": "arm_q/1", "joints": '["right_elbow_joint"]',
                                                   "fps": "30.0"}),
             "NaN": ({"frame": np.arange(3), "right_elbow_joint": np.array([0.0, np.nan, 0.0])},
                     {"schema": "arm_q/1", "joints": '["right_elbow_joint"]', "fps": "30.0"})}
    for problem, (columns, meta) in cases.items():
        folder = tmp_path / problem
        out = ArtifactWriter(folder, {})
        out.write_table("arm_q", columns, meta)
        with pytest.raises(FormatError, match=problem) as err:
            read_arm_traj(_published(folder, out))
        assert str(folder / "arm_q.parquet") in str(err.value) and "\n" not in str(err.value)
