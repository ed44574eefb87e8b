"""Where the grasps of a run execute: in-process, a local process pool, or Ray.

Every engine runs :func:`hpr.pipeline.grasps.run_grasp` once per grasp, in the
worker, and hands the returned row to the driver's callback as each grasp finishes.
Seeds depend only on the run seed and the grasp name, so every engine gives the same
numbers.

- ``local`` with ``workers = 1``: in this process (progress bars for epochs too).
- ``local`` with ``workers = N > 1``: :class:`concurrent.futures.ProcessPoolExecutor`
  with the ``spawn`` start method (fork and torch's thread pools do not mix), each
  worker limited to ``torch_threads`` threads (default: CPU count // N) so that N
  workers do not oversubscribe the cores. A worker that dies (a crash in a native
  library, the OOM killer) breaks the pool; the grasps it took down are then rerun
  one by one in fresh single-worker pools, so only the grasp that crashes is
  recorded as failed.
- ``ray``: one Ray task per grasp (``num_cpus = 1``, and ``num_gpus = 1`` where the
  cluster has GPUs and the device is not ``cpu``), at most ``workers`` in flight.
  ``address`` joins an existing cluster (``ray.init(address=...)``); otherwise a local
  one is started and shut down at the end. Workers write the grasp outputs
  themselves, so with a remote cluster the run folder must be on a file system every
  node sees. Ray is optional (``pip install 'hpr[ray]'``) and imported only here.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hpr.errors import HprError

RAY_INSTALL_HINT = "pip install 'hpr[ray]'"


def worker_threads(config) -> int:
    """Torch threads per worker: ``config.torch_threads`` or CPU count // workers (>= 1)."""
    if config.torch_threads > 0:
        return int(config.torch_threads)
    return max(1, (os.cpu_count() or 1) // max(1, int(config.workers)))


def set_torch_threads(threads: int) -> None:
    """Limit this process's intra-op (and, if still possible, inter-op) threads."""
    os.environ["OMP_NUM_THREADS"] = str(threads)
    os.environ["MKL_NUM_THREADS"] = str(threads)
    import torch

    torch.set_num_threads(threads)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:
        pass  # already set, or parallel work has started in this process


def execute(config, job: Callable, refs: list, run_dir: Path, callback: Callable[[Any, dict], None]) -> None:
    """Run ``job`` on every grasp of ``refs`` with the configured engine.

    Parameters
    ----------
    config : RunConfig
    job : callable
        ``job(ref, grasp_dir, config) -> dict`` (see :func:`~hpr.pipeline.grasps.run_grasp`).
    refs : list of GraspRef
    run_dir : Path
    callback : callable
        ``callback(ref, row)`` in the driver, as each grasp finishes (any order).
    """
    if not refs:
        return
    if config.engine == "ray":
        _run_ray(config, job, refs, run_dir, callback)
    elif config.workers <= 1:
        _run_serial(config, job, refs, run_dir, callback)
    else:
        _run_pool(config, job, refs, run_dir, callback)


# --------------------------------------------------------------------- serial
def _run_serial(config, job, refs, run_dir, callback) -> None:
    from hpr.pipeline.grasps import run_grasp

    previous = None
    if config.torch_threads > 0:
        import torch

        previous = torch.get_num_threads()
        torch.set_num_threads(int(config.torch_threads))
    try:
        for ref in refs:
            callback(ref, run_grasp(job, ref, run_dir, config))
    finally:
        if previous is not None:
            import torch

            torch.set_num_threads(previous)


# ----------------------------------------------------------------------- pool
def _init_worker(threads: int) -> None:
    set_torch_threads(threads)


def _pool(workers: int, threads: int):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(
        max_workers=workers, mp_context=mp.get_context("spawn"), initializer=_init_worker, initargs=(threads,)
    )


def _abandon(pool) -> None:
    """Stop a pool now (Ctrl-C): cancel queued grasps and end the running ones.

    A pool worker survives a KeyboardInterrupt in its task and would take the next
    one, and the interpreter waits for workers at exit; ending them is safe because a
    grasp counts as done only once its worker has written ``done.json``.
    """
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        if proc.is_alive():
            proc.terminate()


def _run_pool(config, job, refs, run_dir, callback) -> None:
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    from hpr.pipeline.grasps import record_failure, run_grasp

    threads = worker_threads(config)
    crashed = []
    pool = _pool(min(config.workers, len(refs)), threads)
    try:
        futures = {pool.submit(run_grasp, job, ref, run_dir, config): ref for ref in refs}
        for fut in as_completed(futures):
            ref = futures[fut]
            try:
                row = fut.result()
            except BrokenProcessPool:
                crashed.append(ref)
                continue
            except Exception as exc:  # the row or the job could not be pickled
                row = record_failure(ref, run_dir, f"{type(exc).__name__}: {exc}")
            callback(ref, row)
    except KeyboardInterrupt:
        _abandon(pool)
        raise
    pool.shutdown(wait=True)
    # The pool broke: rerun those grasps alone, so only the one that crashes fails.
    for ref in crashed:
        single = _pool(1, threads)
        try:
            row = single.submit(run_grasp, job, ref, run_dir, config).result()
        except BrokenProcessPool:
            row = record_failure(
                ref, run_dir, "the worker process died while processing this grasp (crash or out of memory)"
            )
        except KeyboardInterrupt:
            _abandon(single)
            raise
        finally:
            single.shutdown(wait=True)
        callback(ref, row)


# ------------------------------------------------------------------------ ray
def import_ray():
    """Import Ray or raise :class:`HprError` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise HprError(f"--engine ray needs Ray, which is not installed here: {RAY_INSTALL_HINT}") from None
    return ray


def _ray_task(threads: int, job, ref, run_dir: str, config) -> dict:
    set_torch_threads(threads)
    from hpr.pipeline.grasps import run_grasp

    return run_grasp(job, ref, Path(run_dir), config)


def _run_ray(config, job, refs, run_dir, callback) -> None:
    from hpr.pipeline.grasps import record_failure

    ray = import_ray()
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": True}
        if config.address:
            ray.init(address=config.address, **kwargs)
        else:
            ray.init(num_cpus=os.cpu_count() or 1, **kwargs)
        started = True
    try:
        gpus = float(ray.cluster_resources().get("GPU", 0.0))
        num_gpus = 1 if gpus >= 1 and config.device != "cpu" else 0
        remote = ray.remote(num_cpus=1, num_gpus=num_gpus, max_retries=0)(_ray_task)
        threads = worker_threads(config)
        todo = iter(refs)
        pending: dict[Any, Any] = {}

        def submit() -> None:
            ref = next(todo, None)
            if ref is not None:
                pending[remote.remote(threads, job, ref, str(run_dir), config)] = ref

        for _ in range(max(1, config.workers)):
            submit()
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for obj in done:
                    ref = pending.pop(obj)
                    try:
                        row = ray.get(obj)
                    except ray.exceptions.RayError as exc:
                        text = str(exc).strip().splitlines()
                        row = record_failure(
                            ref, run_dir, f"Ray task failed: {text[-1] if text else type(exc).__name__}"
                        )
                    callback(ref, row)
                    submit()
        except KeyboardInterrupt:
            for obj in pending:
                ray.cancel(obj, force=True)
            raise
    finally:
        if started:
            ray.shutdown()
