"""Contact-chain settings against the truth, on the dev set only.

    python benchmarks/tune_contacts.py --root data/dev3 [--out results/tuning/contacts.json] \
        [--grid '{"max_distance": [0.02, 0.05]}'] [--truth]

Every setting is the pipeline's chain (`ChainConfig`, which mirrors pipeline.yaml's `contacts.*`
and `segments.*`) with the grid's fields replaced. For each: frame-wise observation
precision/recall and stable-target precision/recall/target error against the ground-truth
contact set (docs/metrics.md), as means over the sequences, and the sequences left without a
stable contact. `--truth` feeds the chain the true hand and object (the construction's own
ceiling). docs/tuning.md says which set this ran on and what was chosen.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import logging
from pathlib import Path

import numpy as np

from c2dex_flow.contacts.observe import silhouette_candidates
from c2dex_flow.geometry.camera import camera_centres
from c2dex_flow.hand import load_human_hand
from c2dex_flow.hoi.contact_causes import ChainConfig, observe, posed, score_chain, segments_of
from c2dex_flow.io.truth import Truth
from c2dex_flow.synth.layout import SequencePaths, list_sequences, read_gt
from c2dex_flow.synth.truth import ground_truth_in_camera

GRID: dict[str, list] = {"max_distance": [0.02, 0.05], "gamma_n": [0.5]}
OBSERVATION_FIELDS = ("gamma_n", "max_distance", "hit", "depth_window", "depth_quantile")


def _load(root: Path, seq: str):
    import importlib.util

    adapter_file = Path(__file__).parents[1] / "datasets/synthetic.py"
    spec = importlib.util.spec_from_file_location("synthetic", adapter_file)
    adapter = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(adapter)

    class Source:
        files = adapter.sources(seq, {"root": root})

    perception = adapter.load_perception(Source)
    gt = read_gt(SequencePaths(root / seq))
    return perception, ground_truth_in_camera(gt), np.asarray(gt["meta"]["held"], bool)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, required=True)
    parser.add_argument("--out", type=Path, default=Path("results/tuning/contacts.json"))
    parser.add_argument("--grid", type=json.loads, default={},
                        help='JSON lists of ChainConfig fields, e.g. \'{"hit": ["nearest"]}\'')
    parser.add_argument("--truth", action="store_true", help="feed the chain the true hand and object")
    args = parser.parse_args()
    if not isinstance(args.grid, dict) or not all(isinstance(v, list) and v for v in args.grid.values()):
        parser.error("--grid: a JSON object of non-empty lists, e.g. '{\"gamma_n\": [0.5, 0.7]}'")
    grid = {**GRID, **args.grid}
    unknown = sorted(set(grid) - {f.name for f in dataclasses.fields(ChainConfig)})
    if unknown:
        parser.error(f"--grid: not ChainConfig fields: {', '.join(unknown)}")
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    hand = load_human_hand("anny")
    rows: dict[str, list[dict]] = {}
    seqs = list_sequences(args.root)
    for seq in seqs:
        est, gt_track, held = _load(args.root, seq)
        truth = Truth.build(hand, gt_track, [], held)
        src, track = posed(hand, est), est
        if args.truth:
            true = posed(hand, gt_track)
            src, track = dataclasses.replace(true, valid=true.valid & src.valid), gt_track
        mesh, poses = track.object.mesh, track.object.poses
        centres = camera_centres(est.camera.world_to_cam, len(src.vertices))
        cam = np.asarray(est.camera.world_to_cam)
        cands = silhouette_candidates(src.vertices, src.faces, mesh, poses, cam, est.camera, src.valid)
        observed = {}
        for values in itertools.product(*grid.values()):
            setting = dict(zip(grid, values, strict=True))
            cfg = dataclasses.replace(ChainConfig(), **setting)
            key = tuple(getattr(cfg, f) for f in OBSERVATION_FIELDS)
            if key not in observed:  # the camera is the estimate's: the images' one
                observed[key] = observe(src, mesh, poses, est, cfg, candidates=cands)
            row = score_chain(observed[key], segments_of(src, poses, centres, cfg), poses, truth, cfg)
            rows.setdefault(json.dumps(setting), []).append({"seq": seq, **row})
        logging.info("%s done", seq)
    summary = []
    for key, per_seq in rows.items():
        mean = {k: float(np.nanmean([r[k] for r in per_seq])) for k in per_seq[0] if k != "seq"}
        mean["seqs_without_stable"] = int(sum(r["n_stable_contacts"] == 0 for r in per_seq))
        summary.append({"setting": json.loads(key), **mean})
    summary.sort(key=lambda r: -r["target_precision"] * r["target_recall"])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"root": str(args.root), "n_seq": len(seqs), "truth_fed": args.truth,
                                    "base": dataclasses.asdict(ChainConfig()), "results": summary}, indent=1))
    for r in summary:
        logging.info("%s obsP %.3f obsR %.3f tgtP %.3f tgtR %.3f err %.1f mm no-stable %d", r["setting"],
                     r["obs_precision"], r["obs_recall"], r["target_precision"], r["target_recall"],
                     r["target_err_mm"], r["seqs_without_stable"])


if __name__ == "__main__":
    main()
