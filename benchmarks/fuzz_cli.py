"""Run N generated command lines (the strategy of tests/cli/test_fuzz.py) and count what went wrong.

Unlike the test, it does not stop at the first failure: it counts tracebacks
(an exception other than SystemExit), exits other than 0/2/3, hangs (a case
past CASE_SECONDS, stopped by SIGALRM) and cases over the memory bound, and
writes every failing command line to the JSON, and counts a "gap found"
with 0 px or a NaN in the output (``empty_found``). It also counts how far each
case got (``outcomes``): a whole detection (``detect_gap`` returned: gap
found or not), refused by the detector (it raised, e.g. no motion), or
refused before any detection (bad options, files, sizes).

Usage::

    python benchmarks/fuzz_cli.py --cases 2000 --json benchmarks/results/fuzz_cli_2000.json
"""

from __future__ import annotations

import argparse
import collections
import signal
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "cli"))

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from test_fuzz import ALLOWED_EXITS, CASE_PEAK_MB, CASE_SECONDS, cli_cases, run_case  # noqa: E402

from gapflyt._shared.jsonio import write_json  # noqa: E402
from gapflyt.bench.record import machine_record  # noqa: E402


class Hang(Exception):
    """A case ran past CASE_SECONDS."""


def _alarm(_signum, _frame):
    raise Hang


class DetectionProbe:
    """Counts the calls of ``gapflyt.perception.detect.detect_gap`` that returned and those that raised.

    The CLI imports ``detect_gap`` when a command runs, so replacing the
    module's attribute sees every call; the real function does the work.
    """

    def __init__(self):
        import gapflyt.perception.detect as detect_module

        self.module, self.real = detect_module, detect_module.detect_gap
        self.returned = self.raised = 0
        detect_module.detect_gap = self

    def __call__(self, *args, **kwargs):
        try:
            result = self.real(*args, **kwargs)
        except BaseException:
            self.raised += 1
            raise
        self.returned += 1
        return result

    def outcome(self, before: tuple[int, int]) -> str:
        """How far the case that started at ``before = (returned, raised)`` got."""
        if self.returned > before[0]:
            return "whole detection"
        if self.raised > before[1]:
            return "refused by the detector"
        return "refused before detection"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    counts = collections.Counter()
    failures, exits, slowest = [], collections.Counter(), [0.0, None]
    outcomes, probe = collections.Counter(), DetectionProbe()
    signal.signal(signal.SIGALRM, _alarm)
    t0 = time.perf_counter()

    @settings(max_examples=args.cases, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(data=st.data())
    def one(data):
        with tempfile.TemporaryDirectory() as tmp:
            cli = data.draw(cli_cases(Path(tmp)))
            signal.alarm(int(CASE_SECONDS))
            before = (probe.returned, probe.raised)
            try:
                code, unexpected, seconds, peak_mb, output = run_case(cli, Path(tmp))
            except Hang:
                counts["hangs"] += 1
                failures.append({"args": cli, "problem": "hang"})
                return
            finally:
                signal.alarm(0)
        counts["cases"] += 1
        exits[code] += 1
        outcomes[f"{cli[0]}: {probe.outcome(before)}, exit {code}"] += 1
        if seconds > slowest[0]:
            slowest[:] = [seconds, cli]
        problem = None
        if unexpected is not None or "Traceback" in output:
            counts["tracebacks"] += 1
            problem = f"{type(unexpected).__name__}: {unexpected}"
        elif code not in ALLOWED_EXITS:
            counts["bad_exits"] += 1
            problem = f"exit {code}: {output[-300:]}"
        elif peak_mb > CASE_PEAK_MB:
            counts["over_memory"] += 1
            problem = f"{peak_mb:.0f} MB"
        elif code == 0 and ("gap found: 0 px" in output or "nan" in output.lower()):
            # Issue 13, point 3: an empty opening is no gap, and no number is NaN.
            counts["empty_found"] += 1
            problem = f"found nothing: {output[-200:]}"
        if problem:
            failures.append({"args": cli, "problem": problem})

    from hypothesis import seed as hypothesis_seed

    hypothesis_seed(args.seed)(one)()
    wall = time.perf_counter() - t0
    result = {"cases": counts["cases"] + counts["hangs"], "tracebacks": counts["tracebacks"],
              "hangs": counts["hangs"], "bad_exits": counts["bad_exits"], "over_memory": counts["over_memory"],
              "empty_found": counts["empty_found"],
              "exits": dict(exits), "outcomes": dict(sorted(outcomes.items())),
              "whole_detections": sum(v for k, v in outcomes.items() if "whole detection" in k),
              "slowest_s": slowest[0], "slowest_args": slowest[1], "wall_s": wall,
              "case_seconds": CASE_SECONDS, "case_peak_mb": CASE_PEAK_MB, "seed": args.seed,
              "failures": failures, "machine": machine_record(),
              "command": " ".join(["python benchmarks/fuzz_cli.py", *sys.argv[1:]])}
    print({k: v for k, v in result.items() if k not in ("failures", "machine")})
    for f in failures[:20]:
        print(f)
    if args.json:
        write_json(args.json, result)


if __name__ == "__main__":
    main()
