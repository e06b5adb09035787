"""Flight benchmark: the whole mission on seeded random scenes, judged geometrically.

Each trial draws a scene (:func:`gapflyt.sim.flight.random_flight_scene`:
shape, textures, Z_F in 1.5–3 m, Z_B in 4–6 m, start offset ±0.5 m, a gap
larger than the Bebop 2 by a drawn tolerance, a quarter of them only 5 cm),
flies :func:`gapflyt.sim.harness.fly_mission` and records the outcome. The paper
reports 85 % success over 150 real flights at up to 2.5 m/s.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections import Counter
from dataclasses import dataclass, field

from gapflyt._shared.validation import check_instance
from gapflyt.bench.executor import TrialsInterrupted, run_trials, seed_list
from gapflyt.bench.record import machine_record
from gapflyt.mission.config import MissionConfig
from gapflyt.sim.flight import FlightScene, FlightSceneParams, random_flight_scene
from gapflyt.sim.harness import fly_mission
from gapflyt.sim.settings import SimulationSettings
from gapflyt.sim.shapes import GAP_SHAPES
from gapflyt.vehicle.airframe import BEBOP2_TX2_BODY
from gapflyt.vehicle.camera_mount import CameraMount

__all__ = ["FlightBenchConfig", "flight_scene", "flight_trial", "wilson_interval", "run_flight_benchmark",
           "summarize_flight_trials"]


@dataclass(frozen=True)
class FlightBenchConfig:
    """Everything a flight trial depends on besides its seed.

    Attributes
    ----------
    mission : MissionConfig
    simulation : SimulationSettings
        Physics rate and the onboard camera's noise, blur and rolling shutter.
    shapes : tuple of str
        Gap shapes drawn from.
    tolerance_range_m : (float, float)
        Range of the drawn tolerance, metres.
    tight_fraction : float
        Fraction of trials with the lower bound of the tolerance exactly.
    """

    mission: MissionConfig = field(default_factory=MissionConfig)
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    shapes: tuple[str, ...] = GAP_SHAPES
    tolerance_range_m: tuple[float, float] = (0.05, 0.30)
    tight_fraction: float = 0.25

    def __post_init__(self):
        check_instance(self.mission, "mission", MissionConfig)
        check_instance(self.simulation, "simulation", SimulationSettings)

    def describe(self) -> dict:
        return dataclasses.asdict(self)


def flight_scene(seed: int, config: FlightBenchConfig | None = None, mount: CameraMount | None = None) -> FlightScene:
    """The scene, start and wind of trial `seed` for the Bebop 2 and its camera mount."""
    config = config or FlightBenchConfig()
    mount = mount or CameraMount()
    params = FlightSceneParams(
        camera_offset_m=float(mount.position_body_m[0]), camera_pitch_deg=mount.uptilt_deg,
        shapes=config.shapes, tolerance_range_m=config.tolerance_range_m, tight_fraction=config.tight_fraction,
    )
    return random_flight_scene(seed, BEBOP2_TX2_BODY.frontal_semi_axes_m, camera=mount.camera, params=params)


def flight_trial(seed: int, config: FlightBenchConfig) -> dict:
    """Fly trial `seed`; a JSON-ready record of the outcome."""
    flight = flight_scene(seed, config)
    result = fly_mission(flight, config.mission, seed=seed, simulation=config.simulation)
    return {"seed": seed, "shape": flight.scene.shape, "tolerance_m": flight.tolerance_m, **result.summary()}


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % for the default `z`)."""
    if trials <= 0:
        return (0.0, 1.0)
    p = successes / trials
    denom = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def run_flight_benchmark(trials: int = 150, first_seed: int = 0, config: FlightBenchConfig | None = None,
                         workers: int = 1, on_result=None, done: dict | None = None) -> dict:
    """Run the benchmark; the JSON object the CLI prints and writes.

    `done` holds trials by seed that ran before (``--resume``, see
    :func:`gapflyt.bench.resume.load_resume`); they are not run again.

    Keys: ``trials``, ``speed_mps``, ``seeds``, ``success_rate``, ``ci95``,
    ``failures`` ({cause: count}), ``realtime_factor`` (simulated over
    wall-clock seconds of the missions, summed over trials),
    ``realtime_factor_cpu`` (over processor seconds: what the machine could
    do unshared), ``wall_s``, ``seconds_per_trial``, ``mean_crossing_speed_mps``,
    ``tight`` (the 5 cm trials: count and successes), ``config``, ``machine``
    and ``per_trial``.
    """
    config = check_instance(FlightBenchConfig() if config is None else config, "config", FlightBenchConfig)
    seeds = seed_list(first_seed, trials)
    t0 = time.perf_counter()
    try:
        results = run_trials(functools.partial(flight_trial, config=config), seeds, workers=workers,
                             on_result=on_result, done=done)
    except TrialsInterrupted as exc:
        exc.partial = summarize_flight_trials(exc.results, seeds, config, time.perf_counter() - t0)
        raise
    return summarize_flight_trials(results, seeds, config, time.perf_counter() - t0)


def summarize_flight_trials(results: list[dict], seeds: list[int], config: FlightBenchConfig, wall_s: float) -> dict:
    """The benchmark's JSON object from the trials done, which may be fewer than `seeds` (an interrupt).

    ``partial`` says whether every seed ran, ``seeds_done`` which did; the
    rates of no trial at all are None.
    """
    n = len(results)
    wins = sum(r["success"] for r in results)
    tight = [r for r in results if r["tolerance_m"] <= config.tolerance_range_m[0] + 1e-9]
    sim_s = sum(r["time_s"] for r in results)
    mission_s = sum(r["wall_s"] for r in results)
    cpu_s = sum(r["cpu_s"] for r in results)
    speeds = [r["crossing_speed_mps"] for r in results if r["crossing_speed_mps"] is not None]
    return {
        "trials": n,
        "partial": n < len(seeds),
        "trials_requested": len(seeds),
        "speed_mps": config.mission.forward_speed_mps,
        "seeds": [seeds[0], seeds[-1]],
        "seeds_done": [r["seed"] for r in results],
        "success_rate": wins / n if n else None,
        "ci95": list(wilson_interval(wins, n)),
        "failures": dict(Counter(r["status"] for r in results if not r["success"])),
        "realtime_factor": sim_s / mission_s if mission_s > 0 else None,
        "realtime_factor_cpu": sim_s / cpu_s if cpu_s > 0 else None,
        "wall_s": wall_s,
        "seconds_per_trial": mission_s / n if n else None,
        "mean_crossing_speed_mps": sum(speeds) / len(speeds) if speeds else None,
        "tight": {"trials": len(tight), "successes": sum(r["success"] for r in tight)},
        "config": config.describe(),
        "machine": machine_record(),
        "per_trial": results,
    }
