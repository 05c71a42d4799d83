"""Artifact reuse of the paper's tables (issue 11), read from a computed cache (run `make demo`,
or `c2dex run tables` with the same `--set`s, first):

- how many of the nodes the four tables need are distinct artifacts, and per variant how many
  of its nodes share their artifact with the full method's (same task, same sequence, same key);
- which tasks a changed retargeting weight (`retarget.solve.lambda_lap` × 0.8) makes stale:
  it must be retargeting, simulation and the tables only.

Writes results/bench/reuse.json. Static: nothing is computed.
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

from report import write_result

from c2dex_flow.flow.config import load_pipeline
from c2dex_flow.flow.inspect import StatusWalker
from c2dex_flow.flow.planner import Session

ROOT = Path(__file__).resolve().parents[1]
ALLOWED = {"retarget_solve", "gt_retarget_solve", "retarget_eval", "gt_retarget_eval", "replay",
           "rl_refine", "table_e2e", "table_ablation", "table_retarget"}


def _statuses(overrides: list[str], dataset: str):
    session = Session(load_pipeline(ROOT / "pipeline.yaml", overrides))
    nodes = session.nodes(["tables"], dataset, None, ["full"])
    return StatusWalker(session).walk(nodes)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="synth")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="the parameters the tables ran with (`make bench-reuse` passes the "
                             "Makefile's QUICK profile; none: the pipeline defaults)")
    parser.add_argument("--out", default=str(ROOT / "results" / "bench" / "reuse.json"))
    args = parser.parse_args()
    overrides = args.overrides
    statuses = _statuses(overrides, args.dataset)
    missing = [s for s in statuses if s.key is None or s.state != "done"]
    if missing:
        raise SystemExit(f"bench_reuse: {len(missing)} of {len(statuses)} nodes are not computed "
                         f"(first: {missing[0].node}); run `make demo` (or `c2dex run tables`) first")
    keys = {(s.node.task, s.node.seq, s.node.variant, s.node.variants): s.key for s in statuses}
    full = {(t, seq): k for (t, seq, v, _), k in keys.items() if v == "full"}
    shared: dict[str, dict[str, int]] = {}
    for (task, seq, variant, _), key in keys.items():
        if variant in (None, "full"):
            continue
        row = shared.setdefault(variant, {"nodes": 0, "shared_with_full": 0})
        row["nodes"] += 1
        row["shared_with_full"] += int(full.get((task, seq)) == key)
    changed = [*overrides, "retarget.solve.lambda_lap=400.0"]
    stale = Counter(s.node.task for s in _statuses(changed, args.dataset) if s.state != "done")
    result = {"dataset": args.dataset, "overrides": overrides or "none (the pipeline defaults)",
              "nodes": len(statuses), "artifacts": len(set(keys.values())),
              "shared_with_full": shared,
              "lambda_lap_change": {"stale_tasks": dict(sorted(stale.items())),
                                    "only_retarget_sim_tables": set(stale) <= ALLOWED}}
    write_result(args.out, result)


if __name__ == "__main__":
    main()
