"""Schedule nodes: resolve keys as inputs finish, reuse what the store has, run the rest."""

from __future__ import annotations

import os
import shutil
import time
from collections import Counter, defaultdict, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .errors import DamagedArtifact, PipelineError
from .executors import Executor
from .planner import Node, Session
from .progress import Progress
from .worker import Result

COMPUTED, CACHED, FAILED, SKIPPED = "computed", "cached", "failed", "skipped"


@dataclass
class Outcome:
    node: Node
    status: str
    key: str | None = None
    error: str | None = None
    traceback: str | None = None


@dataclass
class RunReport:
    outcomes: list[Outcome] = field(default_factory=list)
    wall_s: float = 0.0

    def count(self, status: str) -> int:
        return sum(o.status == status for o in self.outcomes)

    @property
    def failures(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.status == FAILED]

    @property
    def ok(self) -> bool:
        return not any(o.status in (FAILED, SKIPPED) for o in self.outcomes)

    def summary(self) -> str:
        return (f"{len(self.outcomes)} task runs in {self.wall_s:.2f} s: "
                f"{self.count(COMPUTED)} computed, {self.count(CACHED)} cached, "
                f"{self.count(FAILED)} failed, {self.count(SKIPPED)} skipped")


def _flatten(up: dict) -> list[Node]:
    out: list[Node] = []
    for value in up.values():
        out.extend([value] if isinstance(value, Node) else value.values())
    return out


def run_nodes(session: Session, nodes: Sequence[Node], executor_factory: Callable[[], Executor],
              progress: bool | None = None) -> RunReport:
    """Run `nodes` (topologically ordered, upstream closure included)."""
    start = time.perf_counter()
    report = RunReport()
    node_set = set(nodes)
    children: dict[Node, list[Node]] = defaultdict(list)
    waiting: dict[Node, int] = {}
    for node in nodes:
        ups = [u for u in _flatten(session.upstream(node)) if u in node_set]
        waiting[node] = len(ups)
        for u in ups:
            children[u].append(node)
    ready = deque(n for n in nodes if waiting[n] == 0)
    digests: dict[Node, str] = {}
    resolved: dict[str, str] = {}          # key → digest, this run
    inflight: dict[str, list[Node]] = {}   # key → nodes waiting for it
    queued: deque = deque()                # (job) not yet submitted (capacity)
    executor: Executor | None = None
    used = 0.0
    slots: dict[str, float] = {}           # key → cpu slots its job holds
    bar = Progress(Counter(n.task for n in nodes), progress)
    skipped: set[Node] = set()

    def finish(node: Node, status: str, key: str, digest: str) -> None:
        digests[node] = digest
        report.outcomes.append(Outcome(node, status, key))
        bar.advance(node.task)
        for child in children[node]:
            waiting[child] -= 1
            if waiting[child] == 0 and child not in skipped:
                ready.append(child)
        _export(session, node, key)

    def fail(node: Node, key: str | None, error: str, tb: str | None = None) -> None:
        report.outcomes.append(Outcome(node, FAILED, key, error, tb))
        bar.advance(node.task)
        stack = list(children[node])
        while stack:
            child = stack.pop()
            if child in skipped:
                continue
            skipped.add(child)
            report.outcomes.append(Outcome(child, SKIPPED, None, f"upstream {node} failed"))
            bar.advance(child.task)
            stack.extend(children[child])

    try:
        while ready or inflight:
            while ready:
                node = ready.popleft()
                try:
                    kp = session.key_parts(node, digests)
                except (PipelineError, OSError, ValueError) as exc:
                    fail(node, None, str(exc).splitlines()[0] if str(exc) else repr(exc))
                    continue
                session.remember_key(node, kp.key)
                if kp.key in resolved:
                    finish(node, CACHED, kp.key, resolved[kp.key])
                elif kp.key in inflight:
                    inflight[kp.key].append(node)
                else:
                    manifest = session.store.valid_manifest(node.task, kp.key)
                    if manifest is not None:
                        resolved[kp.key] = manifest["digest"]
                        finish(node, CACHED, kp.key, manifest["digest"])
                    else:
                        inflight[kp.key] = [node]
                        queued.append(session.job(node, kp))
            if executor is None and queued:
                executor = executor_factory()
            while queued and executor is not None:
                need = min(queued[0].cpu, executor.capacity)
                if used > 0 and used + need > executor.capacity:
                    break
                job = queued.popleft()
                used += need
                slots[job.key] = need
                executor.submit(job)
            if not inflight:
                break
            assert executor is not None
            for result in executor.wait():
                job_nodes = inflight.pop(result.key)
                used -= slots.pop(result.key)
                _settle(result, job_nodes, resolved, finish, fail)
    finally:
        if executor is not None:
            executor.shutdown()
        bar.close()
        _save_refs(session, report)
        session.close()
    report.wall_s = time.perf_counter() - start
    return report


def _settle(result: Result, job_nodes: list[Node], resolved: dict[str, str],
            finish: Callable, fail: Callable) -> None:
    if result.ok and result.digest is not None:
        resolved[result.key] = result.digest
        status = COMPUTED if result.computed else CACHED
        for i, node in enumerate(job_nodes):
            finish(node, status if i == 0 else CACHED, result.key, result.digest)
    else:
        for node in job_nodes:
            fail(node, result.key, result.error or "failed", result.traceback)


def _export(session: Session, node: Node, key: str) -> None:
    """Copy an artifact's declared exports to their results paths (also on cache hits)."""
    spec = session.pipeline.tasks[node.task]
    if not spec.exports:
        return
    folder = session.store.artifact_dir(node.task, key)
    for name, template in spec.exports:
        target = export_path(session, template, node)
        source = folder / name
        if not source.is_file():
            raise DamagedArtifact(f"{folder}: declared export '{name}' was not written by the task")
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        shutil.copyfile(source, tmp)
        os.replace(tmp, target)


def _save_refs(session: Session, report: RunReport) -> None:
    groups: dict[tuple[str, str, str], dict[str, str]] = defaultdict(dict)
    for o in report.outcomes:
        if o.status in (COMPUTED, CACHED) and o.key:
            groups[(o.node.dataset, o.node.ref_variant, o.node.task)][o.node.label] = o.key
    for (dataset, variant, task), entries in groups.items():
        session.store.update_refs(dataset, variant, task, entries)


def export_path(session: Session, template: str, node: Node) -> Path:
    return session.pipeline.root / template.format(
        dataset=node.dataset, variant=node.ref_variant, seq=node.seq or "all", task=node.task)
