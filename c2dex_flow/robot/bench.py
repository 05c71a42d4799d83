"""Timing of the robot-hand FK: `python -m c2dex_flow.robot.bench [hand] [frames]` prints JSON."""

from __future__ import annotations

import json
import statistics
import sys
import time

import torch

from .loader import load_robot_hand


def benchmark_fk(name: str = "inspire", frames: int = 72, repeats: int = 50,
                 warmup: int = 5) -> dict[str, float | int | str]:
    """Median wall time (ms) of keypoints forward, and forward+backward, for `frames` frames."""
    hand = load_robot_hand(name)
    gen = torch.Generator().manual_seed(0)
    lo, hi = hand.limits[:, 0], hand.limits[:, 1]
    q = (lo + torch.rand(frames, len(lo), generator=gen) * (hi - lo)).requires_grad_()

    def forward() -> None:
        with torch.no_grad():
            hand.keypoints(q)

    def forward_backward() -> None:
        hand.keypoints(q).positions.square().sum().backward()

    out: dict[str, float | int | str] = {"hand": hand.name, "frames": frames,
                                         "threads": torch.get_num_threads()}
    for label, fn in (("keypoints_forward_ms", forward),
                      ("keypoints_forward_backward_ms", forward_backward)):
        for _ in range(warmup):
            fn()
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            fn()
            times.append((time.perf_counter() - start) * 1e3)
        out[label] = round(statistics.median(times), 3)
    return out


if __name__ == "__main__":
    args = sys.argv[1:]
    print(json.dumps(benchmark_fk(args[0] if args else "inspire",
                                  int(args[1]) if len(args) > 1 else 72)))
