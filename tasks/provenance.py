"""Where a table's numbers came from, for its caption: the sequences' generator, the budget."""

import json
from pathlib import Path


def generator(source) -> str:
    """What made the sequence: SynthHOI's `gt/meta.json` `generator`, else the dataset adapter."""
    gt = source.files.get("gt")
    meta = Path(gt) / "meta.json" if gt else None
    if meta is not None and meta.is_file():
        return str(json.loads(meta.read_text()).get("generator", "unknown"))
    return f"{source.adapter} adapter"


BUDGET_PARAMS = ("tables.profile", "hoi.iterations", "retarget.solve.iterations", "sim.ppo.iterations",
                 "sim.env.num_envs")   # a table task lists these under `params:` to state its budget


def budget(params) -> str:
    """The compute budget the numbers were made with, from the parameters themselves."""
    p = params
    return (f"{p['tables.profile']} profile: HOI {p['hoi.iterations']} iterations, retargeting "
            f"{p['retarget.solve.iterations']} iterations, PPO {p['sim.ppo.iterations']} iterations × "
            f"{p['sim.env.num_envs']} envs")
