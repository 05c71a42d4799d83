"""Model benchmark: forward+backward for T = 72 frames (goal ≤ 30 ms each, this machine).

Writes results/bench/models.json with the median over repeats (after warm-up) of:
  human_hand_ms     anny hand: vertices + keypoints from pose, global rotation, translation
  human_hand_normals_ms   the same with vertex normals in the loss
  inspire_fk_ms     Inspire keypoints from the 6 actuated joints
  sdf_query_ms      object SDF at every hand vertex of all 72 frames (72 × 1609 points)
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from report import write_result

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.hand import load_human_hand
from c2dex_flow.robot import load_robot_hand
from c2dex_flow.synth.objects import object_mesh

T = 72


def timed(fn, repeats: int) -> float:
    for _ in range(3):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return round(1e3 * statistics.median(times), 3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--out", default="results/bench/models.json")
    args = parser.parse_args()
    hand = load_human_hand("anny")
    pose = (torch.randn(T, 15, 3) * 0.3).requires_grad_(True)
    rot = (torch.randn(T, 3) * 0.3).requires_grad_(True)
    transl = torch.zeros(T, 3, requires_grad=True)

    def human(normals: bool = False):
        out = hand(pose, None, rot, transl)
        loss = out.vertices.sum() + out.keypoints.sum() + (out.normals.sum() if normals else 0)
        loss.backward()

    robot = load_robot_hand("inspire")
    lo, hi = robot.limits[:, 0], robot.limits[:, 1]
    q = lo + torch.rand(T, len(robot.joint_names)) * (hi - lo)
    q.requires_grad_(True)

    def inspire():
        kp, _ = robot.keypoints(q)
        kp.sum().backward()

    model = ObjectModel.from_trimesh(object_mesh("005_tomato_soup_can"))
    with torch.no_grad():
        verts = hand(pose.detach(), None, rot.detach(), transl.detach()).vertices * 0.5
    points = verts.clone().requires_grad_(True)

    def sdf():
        model.sdf(points).sum().backward()

    result = {
        "frames": T, "repeats": args.repeats, "threads": torch.get_num_threads(),
        "human_hand_ms": timed(human, args.repeats),
        "human_hand_normals_ms": timed(lambda: human(True), args.repeats),
        "inspire_fk_ms": timed(inspire, args.repeats),
        "sdf_query_ms": timed(sdf, args.repeats), "sdf_points": int(points[..., 0].numel()),
        "goal_ms": 30.0,
        "machine": {"torch": torch.__version__},
    }
    write_result(args.out, result)


if __name__ == "__main__":
    main()
