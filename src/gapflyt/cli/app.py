"""The ``gapflyt`` command line tool: the Typer app and the commands it registers.

Each command group lives in its own module, which never imports this one:

``gapflyt.cli.detect``  ``detect``, ``scene``, ``demo``
``gapflyt.cli.fly``     ``fly``, ``bench fly``
``gapflyt.cli.report``  ``report``
``gapflyt.cli.track``   ``track``, ``bench track``
``gapflyt.cli.bench``   ``bench detect``, ``bench table``, ``bench flow``
``gapflyt.cli.dataset`` ``bench dataset``
``gapflyt.cli.vehicle`` ``hil``, ``bench hil``, the real-vehicle path of ``fly --vehicle``
``gapflyt.cli.bag``     ``bag info``
``gapflyt.cli.reading`` ``bench read``

Exit status: 0 success, 1 mission failed (``fly``), 2 bad input (with a
message naming the problem), 3 no gap found (with a one-line reason); see
:mod:`gapflyt.cli._common`.
"""

from __future__ import annotations

import typer

from gapflyt.cli import bag, bench, dataset, detect, fly, reading, report, track, vehicle
from gapflyt.cli._common import EXIT_BAD_INPUT, EXIT_NO_GAP, EXIT_OK
from gapflyt.cli.replay import replay

__all__ = ["app", "bench_app", "main", "EXIT_OK", "EXIT_BAD_INPUT", "EXIT_NO_GAP"]

app = typer.Typer(
    name="gapflyt",
    help="Find an unknown gap with one moving camera (TS²P) and fly through it.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(help="Benchmarks that reproduce the paper's tables.", no_args_is_help=True)
app.add_typer(bench_app, name="bench")
app.add_typer(bag.bag_app, name="bag")

# Registration order is the order of `gapflyt --help`.
for command in (detect.detect, detect.scene, detect.demo, fly.fly, vehicle.hil, report.report, track.track):
    app.command()(command)
app.command()(replay)
for name, command in (("detect", bench.bench_detect), ("dataset", dataset.bench_dataset),
                      ("invariance", dataset.bench_invariance), ("table", bench.bench_table),
                      ("flow", bench.bench_flow),
                      ("fly", fly.bench_fly), ("track", track.bench_track), ("hil", vehicle.bench_hil),
                      ("read", reading.bench_read)):
    bench_app.command(name)(command)


def main() -> None:  # pragma: no cover - entry point
    """Run the tool on ``sys.argv``."""
    app()
