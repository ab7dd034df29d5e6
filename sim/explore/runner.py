"""Running the variants in parallel: on this machine's cores or on a Ray cluster (9.3).

Workers are processes (the GIL): each imports the rehearsal once (:func:`warm_up`), keeps
its renderer and runs many variants, its threads within its share of the cores
(:func:`thread_share`). :func:`run_local` uses a process pool (``spawn``: no GL context
or thread is inherited); :func:`run_ray` one Ray actor per worker (``aer-robot[cluster]``).
Both call ``on_result`` in this process as each variant finishes, in the order they
finish. A variant whose worker fails (it died, Ray lost it) is a failed row, never the
end of the run. On Ctrl-C the workers are stopped and the interrupt goes on to the caller.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import socket
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import replace
from typing import Any

from aer_robot.errors import AerError, InputError, SourceLocation
from aer_robot.sim.explore.variants import Variant
from aer_robot.sim.explore.worker import (
    Settings,
    VariantResult,
    failed,
    run_variant,
    thread_env,
    thread_share,
    warm_up,
)

OnResult = Callable[[Variant, VariantResult], None]
#: what a worker's failure can raise in the caller besides our own errors: a worker that
#: died (BrokenProcessPool is a RuntimeError), an error MuJoCo or numpy raised in it
WORKER_FAILURES: tuple[type[BaseException], ...] = (
    AerError, RuntimeError, ValueError, ArithmeticError, LookupError, TypeError, OSError,
    MemoryError,
)


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _init_worker(threads: int) -> None:
    # Ctrl-C in a terminal reaches the whole process group: the parent decides, the
    # workers are stopped by it (and would print a traceback each otherwise)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    warm_up(threads)


@contextmanager
def _worker_env(threads: int) -> Iterator[None]:
    """The thread variables in this process's environment while it starts its workers
    (they take it at spawn, before they import numpy), as they were afterwards."""
    env = thread_env(threads)
    os.environ.update(env)
    try:
        yield
    finally:
        for name in env:
            os.environ.pop(name, None)


def run_local(variants: Sequence[Variant], settings: Settings, workers: int,
              on_result: OnResult) -> None:
    """Run the variants on ``workers`` processes of this machine, each with
    ``cores // workers`` cores' worth of threads (:func:`thread_share`)."""
    n = max(1, min(workers, len(variants)))
    threads = thread_share(default_workers(), n)
    settings = replace(settings, threads=threads)
    with _worker_env(threads):
        pool = ProcessPoolExecutor(max_workers=n, initializer=_init_worker,
                                   initargs=(threads,),
                                   mp_context=multiprocessing.get_context("spawn"))
        pending: dict[Future[VariantResult], Variant] = {
            pool.submit(run_variant, v, settings): v for v in variants}
    try:
        while pending:
            done, _ = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for fut in done:
                variant = pending.pop(fut)
                try:
                    result = fut.result()
                except WORKER_FAILURES as exc:
                    result = failed(variant, f"worker failed: {type(exc).__name__}: {exc}")
                on_result(variant, result)
    except BaseException:
        _stop(pool)
        raise
    pool.shutdown(wait=True)


def _stop(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now: cancel what has not started and end the running workers (3.11's
    ProcessPoolExecutor has no public way to; 3.14 adds ``terminate_workers``)."""
    processes: dict[int, Any] = dict(getattr(pool, "_processes", None) or {})
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes.values():
        if proc.is_alive():
            proc.terminate()
    for proc in processes.values():
        proc.join(timeout=5.0)


def run_ray(variants: Sequence[Variant], settings: Settings, address: str,
            workers: int | None, on_result: OnResult) -> None:
    """Run the variants on the Ray cluster at ``address`` (``HOST:PORT`` of its head, or
    ``auto``), one actor per worker (default: one per CPU of the cluster). The scene and
    any sketch or edits file given by path must be readable at that path on every node
    (shipped names always are); what the variants write comes back to this process."""
    try:
        import ray
    except ImportError:
        raise AerError("--cluster needs Ray: pip install \"aer-robot[cluster]\"") from None
    from ray.exceptions import RayError

    check_cluster(address)
    try:
        ray.init(address=address, logging_level=logging.ERROR, log_to_driver=False)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise AerError(f"cannot reach the Ray cluster at {address!r}: {exc}") from None
    try:
        resources: dict[str, float] = ray.cluster_resources()  # type: ignore[no-untyped-call]
        n = workers or max(1, int(resources.get("CPU", 1)))
        actor_cls = ray.remote(num_cpus=1)(_RayWorker)  # a share of one core each
        settings = replace(settings, threads=1)
        actors = [actor_cls.remote() for _ in range(max(1, min(n, len(variants))))]
        queue = list(variants)
        running: dict[Any, tuple[Any, Variant]] = {}

        def feed(actor: Any) -> None:
            if queue:
                v = queue.pop(0)
                running[actor.run.remote(v, settings)] = (actor, v)

        for actor in actors:
            feed(actor)
        while running:
            done, _ = ray.wait(list(running), num_returns=1, timeout=0.5)
            for ref in done:
                actor, variant = running.pop(ref)
                try:
                    result = ray.get(ref)
                except RayError as exc:
                    result = failed(variant, f"worker failed: {type(exc).__name__}: "
                                             f"{str(exc).splitlines()[0]}")
                    actor = actor_cls.remote()  # the actor may be gone: a fresh one
                on_result(variant, result)
                feed(actor)
    finally:
        ray.shutdown()


def check_cluster(address: str, timeout_s: float = 10.0) -> None:
    """Fail fast on a head that is not listening (``ray.init`` retries for minutes)."""
    if address == "auto" or "://" in address:
        return
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        raise InputError(SourceLocation("--cluster"), repr(address),
                         "HOST:PORT of a Ray head (e.g. 10.0.0.5:6379), or auto")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise AerError(f"cannot reach the Ray cluster at {address!r}: "
                       f"{exc.strerror or exc}") from None


class _RayWorker:
    """A Ray actor: imports the rehearsal once, then runs variant after variant."""

    def __init__(self) -> None:
        warm_up(threads=1)

    def run(self, variant: Variant, settings: Settings) -> VariantResult:
        return run_variant(variant, settings)


__all__ = ["WORKER_FAILURES", "check_cluster", "default_workers", "run_local", "run_ray"]
