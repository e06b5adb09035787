"""What the report runs: trial counts and sweep values of the quick, full and tiny runs."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from gapflyt.bench.detect import DetectionBenchConfig
from gapflyt.constants import IMAGE_HEIGHT_PX, IMAGE_WIDTH_PX, SCAN_STEP_M

__all__ = ["ReportConfig", "TEXTURE_SCENARIOS", "TextureScenario", "PRESETS"]


@dataclass(frozen=True)
class TextureScenario:
    """One row of the paper's appendix table (foreground and background setups).

    Attributes
    ----------
    number : int
    foreground, background : str
        The paper's names.
    textures : (str, str)
        The gapflyt textures standing in for them (:data:`gapflyt.sim.TEXTURES`).
    relief_amplitude_m : float
        Depth relief of the foreground (bumpy paper, leaves), metres.

    Scenarios 8–10 have the same setups in the paper; here they run on
    different seed blocks, hence different gaps.
    """

    number: int
    foreground: str
    background: str
    textures: tuple[str, str]
    relief_amplitude_m: float


# Stand-ins: bumpy = newspaper with relief; leaves = the grass photo (foliage)
# with a shallower relief; door = the low-texture wall (white, few marks);
# wall = the "text" photo (a light surface with sparse dark marks, like
# foam-core with logos); cloth = band-limited noise (soft folds).
_STAND_IN = {
    "Bumpy": ("newsprint", 0.08), "Leaves": ("grass", 0.03), "Door": ("low-texture", 0.0),
    "Newspaper": ("newsprint", 0.0), "Wall": ("text", 0.0), "Low-Texture": ("low-texture", 0.0),
    "Cloth": ("noise", 0.0),
}
_ROWS = [
    (1, "Bumpy", "Leaves"), (2, "Bumpy", "Door"), (3, "Bumpy", "Newspaper"), (4, "Bumpy", "Cloth"),
    (5, "Leaves", "Wall"), (6, "Leaves", "Newspaper"), (7, "Cloth", "Wall"), (8, "Low-Texture", "Leaves"),
    (9, "Low-Texture", "Leaves"), (10, "Low-Texture", "Leaves"),
]


def _scenario(number, fg, bg) -> TextureScenario:
    fg_tex, relief = _STAND_IN[fg]
    bg_tex, _ = _STAND_IN[bg]
    if fg_tex == bg_tex:  # bumpy newspaper in front of newspaper: a different paper behind
        bg_tex = "page"
    return TextureScenario(number, fg, bg, (fg_tex, bg_tex), relief)


#: The ten scenarios of the paper's appendix (Z_F ≈ 2.8 m, Z_B ≈ 5.6 m, N = 3).
TEXTURE_SCENARIOS = tuple(_scenario(*row) for row in _ROWS)


@dataclass(frozen=True)
class ReportConfig:
    """Trial counts and sweep values of one report run.

    Attributes
    ----------
    name : str
        "quick", "full" or "tiny" (tests); printed on the page.
    first_seed : int
        Every cell uses seeds ``first_seed .. first_seed + trials - 1``.
    base : DetectionBenchConfig
        Settings every detection cell starts from (the bench's defaults).
    table_trials : int
        Trials per Table II cell for the fast backends and the oracle.
    backend_trials : dict of str to int
        Fewer trials for the slow backends (seconds per flow); 0 leaves a
        backend out of this run (the page says so).
    backends : tuple of str or None
        Flow backends of Table II; None: every available one.
    sweep_trials, scenario_trials : int
    n_values, z_foreground_values_m, image_sizes, scan_steps_m : tuple
        Sweep values (Figs. 10, 7, 9 and the baseline sweep).
    z_background_sweep_m : float
    track_sequences, track_frames : int
        Table III: approach sequences and frames per sequence (0 skips it).
    flight_trials : int
        Trials per speed of the flight benchmark (0 skips it).
    flight_speeds_mps : tuple of float
    real_backends : tuple of str or None
        Backends run on the real frames; None: the Table II backends that
        this run does not leave out.
    scenarios : tuple of int
        Numbers of the texture scenarios to run.
    """

    name: str = "full"
    first_seed: int = 0
    base: DetectionBenchConfig = field(default_factory=DetectionBenchConfig)
    table_trials: int = 150
    backend_trials: dict = field(default_factory=lambda: {"pcaflow": 50, "rlof": 30, "deepflow": 20, "tvl1": 3})
    backends: tuple | None = None
    sweep_trials: int = 50
    scenario_trials: int = 30
    n_values: tuple = (1, 2, 4, 8)
    z_foreground_values_m: tuple = (1.5, 2.6, 3.0)
    z_background_sweep_m: float = 5.7
    image_sizes: tuple = ((IMAGE_HEIGHT_PX, IMAGE_WIDTH_PX), (192, 288), (96, 144), (48, 72), (32, 48))
    scan_steps_m: tuple = (0.01, 0.02, 0.03, 0.05)
    track_sequences: int = 8
    track_frames: int = 60
    flight_trials: int = 20
    flight_speeds_mps: tuple = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
    real_backends: tuple | None = None
    scenarios: tuple = tuple(s.number for s in TEXTURE_SCENARIOS)

    def trials_for(self, backend: str) -> int:
        """Trials of a Table II cell with `backend`."""
        return int(self.backend_trials.get(backend, self.table_trials))

    def describe(self) -> dict:
        d = asdict(self)
        d["base"] = self.base.describe()
        return d


#: Named runs of ``gapflyt report``: "full" (default), "quick" (``--quick``,
#: within 5 minutes on 2 cores) and "tiny" (tests: seconds).
PRESETS = {
    "full": ReportConfig(),
    "quick": ReportConfig(
        name="quick", table_trials=3, backend_trials={"rlof": 1, "deepflow": 1, "tvl1": 0},
        sweep_trials=3, scenario_trials=2, track_sequences=2, track_frames=30,
        flight_trials=2, flight_speeds_mps=(1.0, 2.5),
    ),
    "tiny": ReportConfig(
        # 96×144: the trackers need a few corners on the wall around the gap.
        name="tiny", base=DetectionBenchConfig(image_height=96, image_width=144),
        table_trials=2, backend_trials={}, backends=("dis-ultrafast",), sweep_trials=2, scenario_trials=1,
        n_values=(1, 2), z_foreground_values_m=(1.5, 3.0), image_sizes=((96, 144), (32, 48)),
        scan_steps_m=(SCAN_STEP_M,), track_sequences=1, track_frames=4, flight_trials=0,
        real_backends=("dis-ultrafast",), scenarios=(1, 8),
    ),
}
