"""Run independent, seeded trials on local processes or on a Ray cluster.

A trial is a picklable function of one seed returning a JSON-ready dict, so
the results do not depend on which worker ran which seed, nor in which order,
nor on the executor: :func:`run_trials` hands every executor the same trial
function and puts the results back in seed order.

Executors
---------
``"local"`` (default)
    This process (one worker) or a pool of spawned processes.
``"ray"``
    Ray tasks (optional extra ``gapflyt[ray]``). Connects to the cluster
    named by ``RAY_ADDRESS`` when it is set, else starts a local Ray with
    ``workers`` CPUs.

The executor of calls that do not name one is :func:`default_executor`,
which :func:`using_executor` changes for a block of code, so that a report
can run every benchmark of the package on Ray without threading the choice
through each of them.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed

from gapflyt.errors import InvalidInputError

__all__ = ["EXECUTORS", "run_trials", "seed_list", "default_executor", "using_executor", "check_executor"]

#: Names accepted by :func:`run_trials`.
EXECUTORS = ("local", "ray")

_default = {"name": "local"}
# Whether run_trials started the Ray runtime (then the executor block that
# caused it also stops it).
_ray_started_here = {"flag": False}


def _init_worker():
    # Each process gets one core's share: OpenCV's own thread pool would
    # otherwise oversubscribe the machine.
    import cv2

    cv2.setNumThreads(1)


def _call_in_worker(trial: Callable[[int], dict], seed: int) -> dict:
    """Ray task body: a Ray worker has no pool initializer, so set it up per call."""
    _init_worker()
    return trial(seed)


def check_executor(name: str) -> str:
    """Return `name` if it is a known executor whose package is installed.

    Raises
    ------
    InvalidInputError
        For an unknown name, or ``"ray"`` without Ray installed (the message
        names the extra to install).
    """
    if name not in EXECUTORS:
        raise InvalidInputError(f"unknown executor {name!r}; valid: {', '.join(EXECUTORS)}")
    if name == "ray":
        try:
            import ray  # noqa: F401
        except ImportError as exc:
            raise InvalidInputError(
                "executor 'ray' needs Ray: pip install 'gapflyt[ray]' (or pip install 'ray>=2.9')"
            ) from exc
    return name


def default_executor() -> str:
    """Executor used by :func:`run_trials` calls that do not name one."""
    return _default["name"]


@contextlib.contextmanager
def using_executor(name: str, workers: int = 1) -> Iterator[str]:
    """Make `name` the default executor inside a ``with`` block (not thread-safe).

    With the local executor and ``workers > 1``, one process pool serves
    every :func:`run_trials` call of the block that asks for that many
    workers, so a report of many small benchmarks does not start a pool
    (and import OpenCV in each process) per benchmark.
    """
    check_executor(name)
    previous = dict(_default)
    ray_was_running = _ray_started_here["flag"]
    _default["name"] = name
    pool = None
    if name == "local" and workers > 1:
        ctx = multiprocessing.get_context("spawn")
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker)
        _default["pool"], _default["pool_workers"] = pool, workers
    try:
        yield name
    finally:
        _default.clear()
        _default.update(previous)
        if pool is not None:
            pool.shutdown(cancel_futures=True)
        if name == "ray" and _ray_started_here["flag"] and not ray_was_running:
            import ray

            ray.shutdown()
            _ray_started_here["flag"] = False


def _submit_all(pool, trial, seeds, deliver) -> None:
    futures = {pool.submit(trial, seed): seed for seed in seeds}
    for fut in as_completed(futures):
        deliver(futures[fut], fut.result())


def _run_local(trial, seeds, workers, deliver) -> None:
    if workers == 1:
        for seed in seeds:
            deliver(seed, trial(seed))
        return
    if _default.get("pool") is not None and _default.get("pool_workers") == workers:
        _submit_all(_default["pool"], trial, seeds, deliver)
        return
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker) as pool:
        _submit_all(pool, trial, seeds, deliver)


def _run_ray(trial, seeds, workers, deliver) -> None:
    import ray

    if not ray.is_initialized():
        address = os.environ.get("RAY_ADDRESS")
        if address:
            ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, ignore_reinit_error=True, log_to_driver=False)
        _ray_started_here["flag"] = True
    remote = ray.remote(num_cpus=1)(_call_in_worker)
    # One shared copy of the trial function for all tasks.
    trial_ref = ray.put(trial)
    pending = {remote.remote(trial_ref, seed): seed for seed in seeds}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            deliver(pending.pop(ref), ray.get(ref))


def run_trials(
    trial: Callable[[int], dict],
    seeds: Sequence[int],
    workers: int = 1,
    on_result: Callable[[dict], None] | None = None,
    executor: str | None = None,
) -> list[dict]:
    """Run ``trial(seed)`` for every seed; results come back in seed order.

    Parameters
    ----------
    trial : callable
        Module-level (picklable) function of one integer seed.
    seeds : sequence of int
        The seeds to run, each once.
    workers : int
        Local executor: 1 runs in this process, more uses a process pool
        (spawned processes). Ray: the CPUs of a local Ray started here
        (ignored when connecting to an existing cluster).
    on_result : callable, optional
        Called with each result as it arrives (e.g. to advance a progress bar).
    executor : {"local", "ray"}, optional
        Default: :func:`default_executor`.

    Returns
    -------
    list of dict
        ``trial(seed)`` for each seed, in the order of `seeds`, whichever
        executor ran them.

    Raises
    ------
    InvalidInputError
        For ``workers < 1`` or an executor :func:`check_executor` refuses.
    """
    if workers < 1:
        raise InvalidInputError(f"workers must be >= 1, got {workers}")
    name = check_executor(executor or default_executor())
    results: dict[int, dict] = {}

    def deliver(seed: int, result: dict) -> None:
        results[seed] = result
        if on_result:
            on_result(result)

    (_run_ray if name == "ray" else _run_local)(trial, list(seeds), workers, deliver)
    return [results[s] for s in seeds]


def seed_list(first_seed: int, trials: int) -> list[int]:
    """The seeds of a benchmark: `trials` consecutive integers from `first_seed`.

    Raises
    ------
    InvalidInputError
        For ``trials < 1``.
    """
    if trials < 1:
        raise InvalidInputError(f"trials must be >= 1, got {trials}")
    return list(range(first_seed, first_seed + trials))
