"""Exports: copy declared artifact files to `paths.results`, verified, with a sidecar saying what
they came from; a `--seq` subset never overwrites whole-dataset tables; stale per-sequence files
(figures of sequences no longer in the dataset) are removed after a whole-dataset run.

- per-sequence exports (`{seq}` in the template) are written on every run;
- aggregate/report exports (tables) are written by whole-dataset runs only, each with
  `<table>.json`: dataset root, sequences, variants, parameter digest, key, time.
"""

from __future__ import annotations

import json
import logging
import os
import re
import shutil
import string
import time
from pathlib import Path

from .config import RESULTS_PREFIX
from .errors import DamagedArtifact
from .hashing import digest_value, file_sha256
from .planner import Node, Session

log = logging.getLogger(__name__)
SIDECAR_SUFFIX = ".json"


def is_subset(session: Session, dataset: str) -> bool:
    """Whether this command runs on fewer sequences than the dataset has (`--seq`)."""
    return set(session.chosen_sequences(dataset)) != set(session.sequences(dataset))


def export_path(session: Session, template: str, node: Node) -> Path:
    return session.pipeline.export_target(template, dataset=node.dataset, variant=node.ref_variant,
                                          seq=node.seq or "all", task=node.task)


def _copy_verified(source: Path, sha256: str, target: Path) -> None:
    """Copy through a temporary sibling, checking the copied bytes against the manifest digest."""
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    try:
        shutil.copyfile(source, tmp)
        if file_sha256(tmp) != sha256:
            raise DamagedArtifact(f"{source}: contents do not match the manifest digest (not exported)")
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)


def sidecar(session: Session, node: Node, key: str) -> dict:
    variants = list(node.variants) if node.variant is None else [node.variant]
    params = {v: session.pipeline.variant_params(v) for v in variants}
    return {"dataset": node.dataset, "root": session.dataset_options(node.dataset).get("root"),
            "sequences": session.chosen_sequences(node.dataset), "variants": variants,
            "params_digest": digest_value(params), "overrides": session.pipeline.overrides,
            "task": node.task, "key": key, "time": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def export(session: Session, node: Node, key: str, manifest: dict) -> list[Path]:
    """Copy the node's declared exports (raises on a damaged or missing file: that node fails)."""
    spec = session.pipeline.tasks[node.task]
    if not spec.exports:
        return []
    if node.seq is None and spec.scope != "global" and is_subset(session, node.dataset):
        log.info("%s: a --seq subset run does not overwrite the whole-dataset tables "
                 "(see: c2dex show %s)", node, node.task)
        return []
    folder = session.store.artifact_dir(node.task, key)
    written = []
    for name, template in spec.exports:
        info = manifest.get("files", {}).get(name)
        if info is None:
            raise DamagedArtifact(f"{folder}: declared export '{name}' was not written by the task")
        target = export_path(session, template, node)
        _copy_verified(folder / name, info["sha256"], target)
        if node.seq is None:
            side = target.with_name(target.name + SIDECAR_SUFFIX)
            tmp = side.with_name(f".{side.name}.{os.getpid()}.tmp")
            tmp.write_text(json.dumps(sidecar(session, node, key), indent=1, default=str) + "\n")
            os.replace(tmp, side)
        written.append(target)
    return written


def _pattern(template: str, fields: dict[str, str]) -> tuple[str, re.Pattern]:
    """(glob, regex with a `seq` group) of a per-sequence export template's files."""
    glob_parts, regex_parts = [], []
    for literal, name, _, _ in string.Formatter().parse(template):
        glob_parts.append(literal)
        regex_parts.append(re.escape(literal))
        if name is None:
            continue
        if name == "seq":
            glob_parts.append("*")
            regex_parts.append("(?P<seq>[^/]+)" if "(?P<seq>" not in "".join(regex_parts) else "(?P=seq)")
        else:
            glob_parts.append(fields[name])
            regex_parts.append(re.escape(fields[name]))
    return "".join(glob_parts), re.compile("".join(regex_parts) + r"\Z")


def prune_stale(session: Session, nodes: list[Node]) -> list[Path]:
    """After a whole-dataset run: remove per-sequence exports of sequences the dataset no longer has."""
    removed: list[Path] = []
    groups = {(n.task, n.dataset, n.ref_variant) for n in nodes if n.seq is not None}
    for task, dataset, variant in sorted(groups):
        spec = session.pipeline.tasks[task]
        if not spec.exports or is_subset(session, dataset):
            continue
        current = set(session.sequences(dataset))
        results = session.pipeline.results_dir
        for _, template in spec.exports:
            rel = template.removeprefix(RESULTS_PREFIX)
            glob, regex = _pattern(rel, {"dataset": dataset, "variant": variant, "task": task})
            for path in results.glob(glob):
                match = regex.match(str(path.relative_to(results)))
                if match and match.group("seq") not in current and path.is_file():
                    path.unlink()
                    removed.append(path)
    if removed:
        log.info("removed %d exported file(s) of sequences no longer in the dataset", len(removed))
    return removed
