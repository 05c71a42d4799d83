"""Garbage collection: keep what the pipeline and its variants reach, plus the N newest others."""

from __future__ import annotations

import fcntl
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from .errors import PipelineError
from .inspect import DONE, StatusWalker
from .planner import Session
from .store import MANIFEST


@dataclass
class GcReport:
    kept_current: int = 0
    kept_recent: int = 0
    removed: list[Path] = field(default_factory=list)
    bytes_freed: int = 0
    tmp_removed: int = 0


def _reachable(session: Session) -> set[str]:
    pipeline = session.pipeline
    keep: set[str] = set()
    report_sets = {name for _, name, _, _ in session.store.all_refs() if "+" in name}
    for dataset in pipeline.datasets:
        try:
            session.sequences(dataset)
        except (PipelineError, OSError) as exc:  # cannot list it: keep all it last used
            print(f"c2dex gc: keeping all of dataset '{dataset}' ({exc})")
            keep.update(key for d, _, _, refs in session.store.all_refs() if d == dataset
                        for key in refs.values())
            continue
        variant_sets = [(v,) for v in pipeline.variants] + [tuple(r.split("+")) for r in report_sets]
        for variants in variant_sets:
            if not all(v in pipeline.variants for v in variants):
                continue
            walker = StatusWalker(session)
            for status in walker.walk(session.nodes(list(pipeline.tasks), dataset, None,
                                                    list(variants))):
                if status.state == DONE and status.key:
                    keep.add(status.key)
    return keep


def _size(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def _try_lock(path: Path):
    handle = open(path, "a")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        return None
    return handle


def collect(session: Session, keep_last: int = 50, dry_run: bool = False) -> GcReport:
    store = session.store
    report = GcReport()
    keep = _reachable(session)
    others: list[tuple[float, Path]] = []
    for manifest in store.objects.glob(f"*/*/*/{MANIFEST}"):
        folder = manifest.parent
        if folder.name in keep:
            report.kept_current += 1
        else:
            others.append((manifest.stat().st_mtime, folder))
    others.sort(reverse=True)
    report.kept_recent = min(keep_last, len(others))
    for _, folder in others[keep_last:]:
        store.locks.mkdir(parents=True, exist_ok=True)
        handle = _try_lock(store.locks / f"{folder.name}.lock")
        if handle is None:  # in use by a running task
            continue
        try:
            report.bytes_freed += _size(folder)
            report.removed.append(folder)
            if not dry_run:
                shutil.rmtree(folder, ignore_errors=True)
        finally:
            handle.close()
    if not dry_run and store.tmp.is_dir():
        for tmp in store.tmp.iterdir():
            key = tmp.name.split(".")[0]
            handle = _try_lock(store.locks / f"{key}.lock")
            if handle is not None:  # nobody computes this key: the folder is a leftover
                shutil.rmtree(tmp, ignore_errors=True)
                report.tmp_removed += 1
                handle.close()
    if not dry_run and store.locks.is_dir():
        for lock in store.locks.glob("*.lock"):
            handle = _try_lock(lock)
            if handle is not None:
                os.unlink(lock)
                handle.close()
    return report
