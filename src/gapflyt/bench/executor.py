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

Interrupts
----------
Ctrl-C (SIGINT) stops a run at once: pool workers ignore SIGINT, and the
calling process cancels the queued trials and terminates the running ones
(Ray: cancels its tasks), then raises :class:`TrialsInterrupted`, a
``KeyboardInterrupt`` carrying the trials done so far, so a command can
write them as a partial result and exit 130.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed

from gapflyt._shared.limits import MAX_TRIALS, check_count, check_workers
from gapflyt.errors import InvalidInputError

__all__ = ["EXECUTORS", "TrialsInterrupted", "run_trials", "seed_list", "default_executor", "using_executor",
           "check_executor", "check_trials_argument"]

#: Names accepted by :func:`run_trials`.
EXECUTORS = ("local", "ray")

_default = {"name": "local"}
# Whether run_trials started the Ray runtime (then the executor block that
# caused it also stops it).
_ray_started_here = {"flag": False}


class TrialsInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_trials`: what was done before it.

    Attributes
    ----------
    results : list of dict
        The results of the trials that finished, in seed order.
    seeds_done : list of int
        Their seeds.
    seeds : list of int
        Every seed the run was asked for.
    partial : dict or None
        Set by a benchmark that catches this and summarises `results` (the
        JSON object it would have returned, marked ``"partial": true``)
        before raising it on.
    """

    def __init__(self, results: list[dict], seeds_done: list[int], seeds: list[int]):
        super().__init__(f"interrupted after {len(seeds_done)} of {len(seeds)} trials")
        self.results, self.seeds_done, self.seeds = results, seeds_done, seeds
        self.partial: dict | None = None


def _init_worker():
    # Each process gets one core's share: OpenCV's own thread pool would
    # otherwise oversubscribe the machine.
    import cv2

    cv2.setNumThreads(1)


def _init_pool_worker():
    # Ctrl-C reaches the whole process group; the parent alone decides what
    # happens (it terminates the workers), so no worker prints a traceback.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _init_worker()


def _new_pool(workers: int) -> ProcessPoolExecutor:
    ctx = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_pool_worker)


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel the queued trials and terminate the running ones now, rather than waiting for them."""
    # The worker handles are private, but before Python 3.14's terminate_workers()
    # they are the only way to stop a trial that is running.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(timeout=1.0)
        if process.is_alive():
            process.kill()
            process.join(timeout=1.0)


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
        pool = _new_pool(check_workers(workers))
        _default["pool"], _default["pool_workers"] = pool, workers
    try:
        yield name
    except BaseException:
        if pool is not None:
            _stop_pool(pool)
        raise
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
    try:
        for fut in as_completed(futures):
            deliver(futures[fut], fut.result())
    except BaseException:
        for fut in futures:
            fut.cancel()
        raise


def _run_local(trial, seeds, workers, deliver) -> None:
    if workers == 1:
        for seed in seeds:
            deliver(seed, trial(seed))
        return
    if _default.get("pool") is not None and _default.get("pool_workers") == workers:
        _submit_all(_default["pool"], trial, seeds, deliver)  # using_executor stops its pool on an interrupt
        return
    pool = _new_pool(workers)
    try:
        _submit_all(pool, trial, seeds, deliver)
    except BaseException:
        _stop_pool(pool)
        raise
    pool.shutdown()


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
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                deliver(pending.pop(ref), ray.get(ref))
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise


def run_trials(
    trial: Callable[[int], dict],
    seeds: Sequence[int],
    workers: int = 1,
    on_result: Callable[[dict], None] | None = None,
    executor: str | None = None,
    done: Mapping[int, dict] | None = None,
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
    done : mapping of int to dict, optional
        Results of seeds that ran before (``--resume``): they are taken as
        they are, reported to `on_result`, and not run again.

    Returns
    -------
    list of dict
        ``trial(seed)`` for each seed, in the order of `seeds`, whichever
        executor ran them.

    Raises
    ------
    InvalidInputError
        For `workers` outside 1..:func:`gapflyt._shared.limits.max_workers`,
        `seeds` not a sequence of integers, or an executor
        :func:`check_executor` refuses.
    TrialsInterrupted
        On Ctrl-C (a ``KeyboardInterrupt``), after stopping every worker; it
        holds the results done so far.
    """
    check_workers(workers)
    name = check_executor(executor or default_executor())
    if not callable(trial):
        raise InvalidInputError(f"trial must be a function of one seed, got {type(trial).__name__}")
    if isinstance(seeds, (str, bytes)) or not isinstance(seeds, Sequence):
        raise InvalidInputError(f"seeds must be a sequence of integers, got {type(seeds).__name__}")
    seeds = [check_count(s, "seed", 0, 2**63 - 1) for s in seeds]
    results: dict[int, dict] = {}

    def deliver(seed: int, result: dict) -> None:
        results[seed] = result
        if on_result:
            on_result(result)

    for seed in seeds:
        if done and seed in done:
            deliver(seed, done[seed])
    todo = [s for s in seeds if s not in results]
    try:
        if todo:
            (_run_ray if name == "ray" else _run_local)(trial, todo, workers, deliver)
    except KeyboardInterrupt as exc:
        done = [s for s in seeds if s in results]
        raise TrialsInterrupted([results[s] for s in done], done, seeds) from exc
    return [results[s] for s in seeds]


def check_trials_argument(trials, name: str = "trials") -> int:
    """Return `trials` when it is a count in 1..:data:`gapflyt._shared.limits.MAX_TRIALS`."""
    return check_count(trials, name, 1, MAX_TRIALS)


def seed_list(first_seed: int, trials: int) -> list[int]:
    """The seeds of a benchmark: `trials` consecutive integers from `first_seed`.

    Raises
    ------
    InvalidInputError
        For `trials` outside 1..``MAX_TRIALS`` or a negative or non-integer `first_seed`.
    """
    trials = check_trials_argument(trials)
    first_seed = check_count(first_seed, "first_seed", 0, 2**63 - trials)
    return list(range(first_seed, first_seed + trials))
