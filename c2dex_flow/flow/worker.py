"""Run one task job: lock its key, compute into a temporary folder, publish atomically.

This is the only code that executors ship to their workers (process pool or Ray), so it
depends on nothing but the job description and the store.
"""

from __future__ import annotations

import os
import socket
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import plugins
from .context import Artifact, ArtifactWriter, ParamView, SourceView, TaskContext
from .store import Store

InputRef = tuple[str, str]  # (task, key)


@dataclass
class Job:
    task: str
    key: str
    module_path: str
    func_name: str
    tasks_dir: str
    datasets_dir: str
    cache_dir: str
    root: str
    dataset: str
    seq: str | None
    variant: str | None
    params: dict[str, Any]
    inputs: dict[str, InputRef | dict[str, InputRef]]
    schema: int
    parts: dict[str, Any]
    code_parts: dict[str, str]
    variants: tuple[str, ...] = ()
    source: dict[str, Any] | None = None  # {"files": {name: path}, "options": …, "adapter": …}
    cpu: float = 1.0
    gpu: float = 0.0


@dataclass
class Result:
    key: str
    ok: bool
    computed: bool = False
    digest: str | None = None
    wall_s: float = 0.0
    error: str | None = None
    traceback: str | None = None
    pid: int = field(default_factory=os.getpid)


_functions: dict[tuple[str, str], Callable] = {}
_stores: dict[str, Store] = {}


def _function(job: Job) -> Callable:
    ref = (job.module_path, job.func_name)
    if ref not in _functions:
        plugins.register(plugins.DATASETS_PACKAGE, Path(job.datasets_dir))
        _functions[ref] = plugins.load_function(
            plugins.TASKS_PACKAGE, Path(job.tasks_dir), Path(job.module_path), job.func_name)
    return _functions[ref]


def _store(cache_dir: str) -> Store:
    if cache_dir not in _stores:
        _stores[cache_dir] = Store(Path(cache_dir))
    return _stores[cache_dir]


def _artifact(store: Store, ref: InputRef) -> Artifact:
    task, key = ref
    manifest = store.valid_manifest(task, key)
    if manifest is None:
        raise FileNotFoundError(f"{store.artifact_dir(task, key)}: input artifact missing or damaged")
    return Artifact(store.artifact_dir(task, key), manifest)


def _context(job: Job, store: Store, out: ArtifactWriter) -> TaskContext:
    inputs: dict[str, Any] = {}
    for name, ref in job.inputs.items():
        if isinstance(ref, Mapping):
            inputs[name] = {label: _artifact(store, r) for label, r in ref.items()}
        else:
            inputs[name] = _artifact(store, ref)
    source = None
    if job.source is not None:
        adapter = plugins.load_adapter(Path(job.datasets_dir), job.source["adapter"])
        source = SourceView(job.dataset, job.seq or "", {k: Path(v) for k, v in
                            job.source["files"].items()}, job.source["options"], adapter)
    return TaskContext(task=job.task, dataset=job.dataset, seq=job.seq, variant=job.variant,
                       params=ParamView(job.task, job.params), out=out, inputs=inputs,
                       source=source, variants=job.variants, root=Path(job.root))


def execute(job: Job) -> Result:
    """Compute the artifact for `job.key` unless some process already did; never raises."""
    store = _store(job.cache_dir)
    start = time.perf_counter()
    try:
        with store.lock(job.key):
            store.forget(job.key)
            if store.valid_manifest(job.task, job.key) is not None:  # another run made it
                return Result(job.key, True, False, store.valid_manifest(job.task, job.key)["digest"])
            tmp = store.new_tmp(job.key)
            try:
                out = ArtifactWriter(tmp, {"key": job.key, "schema": str(job.schema),
                                           "task": job.task})
                ctx = _context(job, store, out)
                fn_start = time.perf_counter()
                returned = _function(job)(ctx)
                fn_s = time.perf_counter() - fn_start
                if isinstance(returned, Mapping):
                    for name, columns in returned.items():
                        out.write_table(name, columns)
                elif returned is not None:
                    raise TypeError(f"task '{job.task}' returned {type(returned).__name__}; "
                                    "return None or a mapping of table name → columns")
                manifest = {
                    "key": job.key, "task": job.task, "dataset": job.dataset, "seq": job.seq,
                    "variant": job.variant, "parts": job.parts, "code_parts": job.code_parts,
                    "inputs": {n: r for n, r in job.inputs.items()},
                    "timings": {"fn_s": fn_s, "created": time.time()},
                    "host": socket.gethostname(), "pid": os.getpid(), "info": out.info,
                }
                manifest = store.publish(job.task, job.key, tmp, manifest, out.content)
            except BaseException:
                store.discard(tmp)
                raise
        return Result(job.key, True, True, manifest["digest"], time.perf_counter() - start)
    except Exception as exc:  # reported, never raised: one failure must not stop the others
        message = f"{type(exc).__name__}: {exc}".splitlines()[0] if str(exc) else type(exc).__name__
        return Result(job.key, False, False, None, time.perf_counter() - start,
                      message, traceback.format_exc())
