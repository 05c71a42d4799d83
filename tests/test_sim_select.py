"""The rule that keeps the open-loop execution where it follows the reconstruction better
(`sim.ppo.select_execution`), on hand-made executions with known tracking errors."""

from __future__ import annotations

import numpy as np

from c2dex_flow.sim.batch import Reference
from c2dex_flow.sim.ppo import select_execution, tracking_error
from c2dex_flow.sim.replay import Executed

T = 5


def _executed(offset: float, status: str = "complete") -> Executed:
    t = np.zeros((T, 3))
    t[:, 0] = offset
    return Executed(np.tile(np.eye(3), (T, 1, 1)), t, np.zeros((T, 1)), np.tile(np.eye(3), (T, 1, 1)),
                    np.zeros((T, 3)), np.zeros(T), np.zeros(T, int), np.zeros((T, 5)), status, ["j"])


def _reference() -> Reference:
    eye = np.tile(np.eye(3), (T, 1, 1))
    return Reference(np.zeros((T, 1)), ["j"], np.zeros((T, 1)), eye, np.zeros((T, 3)), eye, np.zeros((T, 3)),
                     np.zeros((T, 5), bool), 30.0)


def test_tracking_error_is_the_mean_distance_and_invalid_is_infinite():
    ref = _reference()
    assert tracking_error(_executed(0.03), ref) == 0.03
    assert tracking_error(_executed(0.0, "unstable"), ref) == float("inf")


def test_the_better_follower_is_kept_and_ties_keep_the_refined_run():
    ref = _reference()
    refined, plain = _executed(0.05), _executed(0.02)
    assert select_execution(refined, plain, ref) == (plain, "open_loop")
    assert select_execution(plain, refined, ref) == (plain, "refined")
    assert select_execution(refined, refined, ref)[1] == "refined"
    assert select_execution(_executed(0.0, "terminated"), plain, ref) == (plain, "open_loop")
