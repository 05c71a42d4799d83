"""Executors only run jobs; the store stays the source of truth.

- inline: in this process, one job at a time (for debugging, pdb works)
- local: a process pool (`-j N`, default = number of cores)
- ray: a Ray cluster (`--ray-address`), or a local one started here; task resources map
  to Ray's num_cpus / num_gpus
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
from collections import deque
from typing import Protocol

from .worker import Job, Result, execute


class Executor(Protocol):
    capacity: int

    def submit(self, job: Job) -> None: ...

    def wait(self) -> list[Result]: ...

    def shutdown(self) -> None: ...


class InlineExecutor:
    capacity = 1

    def __init__(self) -> None:
        self._queue: deque[Job] = deque()

    def submit(self, job: Job) -> None:
        self._queue.append(job)

    def wait(self) -> list[Result]:
        return [execute(self._queue.popleft())]

    def shutdown(self) -> None:
        self._queue.clear()


def _init_worker(threads: int) -> None:
    # one BLAS/torch thread pool per worker sized so workers do not oversubscribe the cores
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, str(threads))


class LocalExecutor:
    def __init__(self, workers: int | None = None) -> None:
        self.capacity = max(1, workers or os.cpu_count() or 1)
        threads = max(1, (os.cpu_count() or 1) // self.capacity)
        self._pool = cf.ProcessPoolExecutor(
            self.capacity, mp_context=multiprocessing.get_context("forkserver"),
            initializer=_init_worker, initargs=(threads,))
        self._futures: set[cf.Future] = set()

    def submit(self, job: Job) -> None:
        self._futures.add(self._pool.submit(execute, job))

    def wait(self) -> list[Result]:
        done, self._futures = cf.wait(self._futures, return_when=cf.FIRST_COMPLETED)
        results = []
        for future in done:
            try:
                results.append(future.result())
            except Exception as exc:  # the worker process itself died (e.g. killed, OOM)
                raise RuntimeError(f"process pool worker died: {exc}") from exc
        return results

    def shutdown(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class RayExecutor:
    def __init__(self, address: str | None = None, num_cpus: int | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise RuntimeError("the Ray executor needs ray: pip install 'c2dex-flow[ray]'") from None
        self._ray = ray
        self._owns_cluster = not ray.is_initialized()
        if self._owns_cluster:
            kwargs = {"address": address} if address else {"num_cpus": num_cpus or os.cpu_count()}
            ray.init(include_dashboard=False, log_to_driver=False, **kwargs)
        resources = ray.cluster_resources()
        self.capacity = max(1, int(resources.get("CPU", 1)))
        self._gpus = float(resources.get("GPU", 0.0))
        self._remote = ray.remote(execute)
        self._pending: list = []

    def submit(self, job: Job) -> None:
        # a request the cluster can never meet would wait forever: clamp it (GPU tasks then
        # run on the CPU, as they do in the other executors)
        options = self._remote.options(num_cpus=min(job.cpu, self.capacity),
                                       num_gpus=min(job.gpu, self._gpus))
        self._pending.append(options.remote(job))

    def wait(self) -> list[Result]:
        done, self._pending = self._ray.wait(self._pending, num_returns=1)
        return list(self._ray.get(done))

    def shutdown(self) -> None:
        for ref in self._pending:
            self._ray.cancel(ref)
        self._pending = []
        if self._owns_cluster:
            self._ray.shutdown()


def make_executor(kind: str, workers: int | None = None, ray_address: str | None = None) -> Executor:
    if kind == "inline":
        return InlineExecutor()
    if kind == "local":
        return LocalExecutor(workers)
    if kind == "ray":
        return RayExecutor(ray_address, workers)
    raise ValueError(f"unknown executor '{kind}' (inline, local, ray)")
