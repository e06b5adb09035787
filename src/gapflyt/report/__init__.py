"""``gapflyt report``: the paper's experiments as one HTML (and Markdown) page.

Main entry point
----------------
build_report(out_dir, config=PRESETS["full"], workers=2, executor="local")
    Runs Table II, Table III, the flight sweep, the sweeps of Figs. 7, 9, 10
    and the scan baseline, the appendix's texture scenarios and the real
    frames; writes ``report.html``, ``report.md``, ``results.json`` and
    ``figures/*.png`` into `out_dir`.

ReportConfig, PRESETS, TEXTURE_SCENARIOS
    Trial counts and sweep values ("full", "quick", "tiny").
"""

from gapflyt.report.build import ReportOutput, build_report
from gapflyt.report.config import (
    PRESETS,
    TEXTURE_SCENARIOS,
    ReportConfig,
    TextureScenario,
)

__all__ = ["build_report", "ReportOutput", "ReportConfig", "PRESETS", "TEXTURE_SCENARIOS", "TextureScenario"]
