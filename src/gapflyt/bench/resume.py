"""Continue an interrupted benchmark from the partial JSON it wrote (``--resume PATH``).

On Ctrl-C a benchmark writes the trials done so far, marked ``"partial": true``
(:class:`gapflyt.bench.executor.TrialsInterrupted`). :func:`load_resume` reads
such a file back and returns the finished trials by seed, after checking that
it was run with the same settings; :func:`gapflyt.bench.executor.run_trials`
then runs only the seeds that are missing, so the resumed result is the one an
uninterrupted run would have given (trials are functions of their seed).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from gapflyt._shared.jsonio import to_jsonable
from gapflyt.errors import InvalidInputError

__all__ = ["load_resume"]

#: Keys under which the benchmarks keep their per-trial records.
PER_TRIAL_KEYS = ("per_trial", "per_sequence")


def _read(path: Path) -> dict:
    try:
        data = json.loads(Path(path).read_text())
    except OSError as exc:
        raise InvalidInputError(f"--resume: cannot read {path}: {exc.strerror or exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InvalidInputError(f"--resume: {path} is not a benchmark's JSON: {exc}") from None
    if not isinstance(data, dict):
        raise InvalidInputError(f"--resume: {path} is not a benchmark's JSON object")
    return data


def _select_run(data: dict, speed_mps: float | None) -> dict | None:
    """The run at `speed_mps` of a flight file or sweep (None: none at that speed); without a speed, the file."""
    if speed_mps is None:
        return data
    runs = data["sweep"] if isinstance(data.get("sweep"), list) else [data]
    return next((r for r in runs if isinstance(r, dict) and r.get("speed_mps") == speed_mps), None)


def load_resume(path, *, seeds: Sequence[int], config: dict, speed_mps: float | None = None) -> dict[int, dict]:
    """The finished trials of the benchmark JSON at `path`, by seed, for a run of `seeds` with `config`.

    Parameters
    ----------
    path : path
        A ``--json`` file of the same benchmark, usually one an interrupt left
        (a complete one is accepted too: nothing is left to run).
    seeds : sequence of int
        The seeds of the run being resumed.
    config : dict
        The run's ``config`` record (the benchmark config's ``describe()``);
        the file's must be the same.
    speed_mps : float, optional
        For flights: the speed whose trials to take (a file or sweep without
        a run at that speed gives no finished trials).

    Raises
    ------
    InvalidInputError
        If the file cannot be read, is not a benchmark's JSON, was run with
        other settings, or holds seeds outside `seeds`.
    """
    path = Path(path)
    data = _select_run(_read(path), speed_mps)
    if data is None:
        return {}
    records = next((data[k] for k in PER_TRIAL_KEYS if isinstance(data.get(k), list)), None)
    if records is None or not all(isinstance(r, dict) and "seed" in r for r in records):
        raise InvalidInputError(f"--resume: {path} has no per-trial records with seeds")
    if to_jsonable(data.get("config")) != to_jsonable(config):
        raise InvalidInputError(f"--resume: {path} was run with other settings; resume with the same options")
    wanted = set(int(s) for s in seeds)
    done = {int(r["seed"]): r for r in records}
    outside = sorted(set(done) - wanted)
    if outside:
        raise InvalidInputError(f"--resume: {path} holds seeds outside this run ({outside[:5]}); "
                                "give the same --trials and --first-seed")
    return done
