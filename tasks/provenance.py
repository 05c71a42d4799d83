"""Where a table's numbers came from, for its caption: the sequences' generator, the budget."""

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np


def generator(source) -> str:
    """What made the sequence: SynthHOI's `gt/meta.json` `generator`, else the dataset adapter."""
    gt = source.files.get("gt")
    meta = Path(gt) / "meta.json" if gt else None
    if meta is not None and meta.is_file():
        return str(json.loads(meta.read_text()).get("generator", "unknown"))
    return f"{source.adapter.__name__.rsplit('.', 1)[-1]} adapter"   # the module's name: `hoi adapter`


BUDGET_PARAMS = ("hoi.iterations", "retarget.solve.iterations", "sim.ppo.iterations",
                 "sim.env.num_envs")   # a table task lists these under `params:` to state its budget


def budget(params) -> str:
    """The compute budget the numbers were made with, from the parameters themselves (no profile
    label: a label could disagree with the numbers, e.g. one `--set` away from either profile)."""
    p = params
    if p["sim.refine"] == "cem":
        c = p["sim.cem"]
        refiner = (f"CEM {c['samples']} samples × {c['iterations']} iterations over {c['horizon']} frames"
                   + (f", re-planned every {c['commit']} frames" if c["feedback"] else ", open loop")
                   + f", passes within {c['budget']:,} copy-frames"
                   + (" until the execution tracks" if c["early_stop"] else ""))
    else:
        refiner = f"PPO {p['sim.ppo.iterations']} iterations × {p['sim.env.num_envs']} envs"
    return (f"budget: HOI {p['hoi.iterations']} iterations, retargeting "
            f"{p['retarget.solve.iterations']} iterations, {refiner}")


def budget_used(artifacts: dict) -> str:
    """What the refinement of these executions actually simulated, from their manifests."""
    used = [a.info.get("env_steps") for a in artifacts.values()]
    used = [int(u) for u in used if u is not None]
    if not used:
        return "refinement frames not recorded"
    early = sum(1 for a in artifacts.values() if a.info.get("stopped") in ("tracks", "open loop tracks")
                or a.info.get("stopped_at_iteration") is not None)
    return (f"refinement used a median {int(np.median(used)):,} env frames per sequence (max {max(used):,}); "
            f"{early} of {len(used)} stopped early")


def collect(artifacts: dict, name_of: Callable[[str, dict], str | None], columns, table: str | None = None
            ) -> tuple[dict[str, list[dict[str, float]]], set[str], set[str]]:
    """Per-sequence rows of `variant/seq`-labelled evaluation artifacts: ({method: [{column:
    value}]}, the sequences, the generators). `name_of(variant, table)` names a row's method, or
    None to leave it out; `table` is the artifact's table to read (its only one by default)."""
    per_seq: dict[str, list[dict[str, float]]] = {}
    seqs: set[str] = set()
    generators: set[str] = set()
    for label, art in sorted(artifacts.items()):
        variant, seq = label.split("/", 1)
        t = art.table(table) if table else art.table()
        name = name_of(variant, t)
        if name is None:
            continue
        seqs.add(seq)
        generators.update(str(g) for g in t.get("generator", ["unknown"]))
        per_seq.setdefault(name, []).append({k: float(t[k][0]) for k in columns})
    return per_seq, seqs, generators
