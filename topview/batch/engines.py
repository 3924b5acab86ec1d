"""Where the clip tasks run: a local process pool (default) or Ray (local or an existing cluster).

Both take the same task function and arguments and yield each task's result as it finishes, so the nightly
driver writes the ledger in completion order and a kill loses at most the tasks in flight.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

log = logging.getLogger(__name__)


def _worker_init(threads: int) -> None:
    os.environ["TOPVIEW_THREADS"] = str(threads)
    os.environ["OMP_NUM_THREADS"] = str(threads)


def threads_per_worker(workers: int) -> int:
    return max(1, (os.cpu_count() or 1) // max(1, workers))


def run_local(fn: Callable[..., dict], jobs: list[tuple], workers: int) -> Iterator[dict]:
    """A spawn-context process pool; a worker that dies (segfault, OOM kill) fails only the tasks it held, and
    the pool is rebuilt for the rest."""
    import multiprocessing as mp

    pending = list(jobs)
    while pending:
        ctx = mp.get_context("spawn")  # no fork: onnxruntime / torch thread pools do not survive a fork
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init,
                                 initargs=(threads_per_worker(workers),)) as pool:
            futures = {pool.submit(fn, *job): job for job in pending}
            pending = []
            broken = False
            while futures:
                done, _ = wait(futures, return_when=FIRST_COMPLETED)
                for fut in done:
                    job = futures.pop(fut)
                    try:
                        yield fut.result()
                    except BrokenProcessPool:
                        broken = True
                        pending.append(job)
                    except Exception as err:  # noqa: BLE001 - e.g. an unpicklable result
                        yield {"clip": job[0], "status": "failed", "stage": "worker", "error": repr(err)}
                if broken:
                    break
            if broken:
                # the tasks that were running when the worker died cannot be told apart from the queued ones:
                # run each of them once more alone; one that kills its worker again is recorded as failed
                pending += [futures[f] for f in futures]
                yield from _isolate(fn, pending, ctx)
                pending = []


def _isolate(fn, jobs, ctx) -> Iterator[dict]:
    for job in jobs:
        with ProcessPoolExecutor(1, mp_context=ctx, initializer=_worker_init, initargs=(threads_per_worker(1),)) as one:
            try:
                yield one.submit(fn, *job).result()
            except BrokenProcessPool:
                yield {"clip": job[0], "status": "failed", "stage": "worker",
                       "error": "the worker process died while running this clip (crash or out of memory)"}


def run_ray(fn: Callable[..., dict], jobs: list[tuple], workers: int, address: str | None = None) -> Iterator[dict]:
    """The same tasks as Ray remote functions, on ``address`` (an existing cluster) or a local instance."""
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                     runtime_env={"env_vars": {"TOPVIEW_THREADS": str(threads_per_worker(workers)),
                                               "OMP_NUM_THREADS": str(threads_per_worker(workers))}})
    try:
        remote = ray.remote(num_cpus=1, max_retries=1)(fn)
        refs = {remote.remote(*job): job for job in jobs}
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                job = refs.pop(ref)
                try:
                    yield ray.get(ref)
                except Exception as err:  # noqa: BLE001 - a worker crash surfaces here
                    yield {"clip": job[0], "status": "failed", "stage": "worker", "error": repr(err)}
    finally:
        if started_here:
            ray.shutdown()


def run_serial(fn: Callable[..., dict], jobs: list[tuple]) -> Iterator[dict]:
    for job in jobs:
        yield fn(*job)
