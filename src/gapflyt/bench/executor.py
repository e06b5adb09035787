"""Run independent, seeded trials on local processes.

A trial is a picklable function of one seed returning a JSON-ready dict, so
the results do not depend on which worker ran which seed, nor in which order.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor

__all__ = ["run_trials", "seed_list"]


def _init_worker():
    # Each process gets one core's share: OpenCV's own thread pool would
    # otherwise oversubscribe the machine.
    import cv2

    cv2.setNumThreads(1)


def run_trials(
    trial: Callable[[int], dict],
    seeds: Sequence[int],
    workers: int = 1,
    on_result: Callable[[dict], None] | None = None,
) -> list[dict]:
    """Run ``trial(seed)`` for every seed; results come back in seed order.

    Parameters
    ----------
    trial : callable
        Module-level (picklable) function of one integer seed.
    seeds : sequence of int
    workers : int
        1 runs in this process; more uses a process pool (spawned processes).
    on_result : callable, optional
        Called with each result as it arrives (e.g. to advance a progress bar).
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    results: dict[int, dict] = {}
    if workers == 1:
        for seed in seeds:
            results[seed] = trial(seed)
            if on_result:
                on_result(results[seed])
    else:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker) as pool:
            futures = {pool.submit(trial, seed): seed for seed in seeds}
            from concurrent.futures import as_completed

            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                if on_result:
                    on_result(results[futures[fut]])
    return [results[s] for s in seeds]


def seed_list(first_seed: int, trials: int) -> list[int]:
    """The seeds of a benchmark: `trials` consecutive integers from `first_seed`."""
    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    return list(range(first_seed, first_seed + trials))


