"""``gapflyt bench hil``: whole missions hardware-in-the-loop over the Tello and MAVLink adapters.

Each trial is :func:`gapflyt.hil.mission.fly_hil_mission` (a peer process on
127.0.0.1 with the rotorpy model, the onboard camera and the judge; the
unchanged client and mission; netem on every datagram), in real time. With
``cut_state_after_s`` every trial stops the peer's state stream that long
into the mission: the flight must end in hover (or land) within 0.5 s
(``stopped_within_0_5_s``). :func:`measure_stick_gain` is the Tello
stick-gain measurement: step responses of the loopback Tello.
"""

from __future__ import annotations

import functools
import statistics
import time
from collections import Counter

import numpy as np

from gapflyt.bench.executor import run_trials, seed_list
from gapflyt.bench.fly import wilson_interval
from gapflyt.bench.record import machine_record
from gapflyt.hil.mission import HilConfig, fly_hil_mission
from gapflyt.links.errors import LinkError

__all__ = ["LAUNCH_FAILED", "STOP_LIMIT_S", "hil_trial", "measure_stick_gain", "run_hil_benchmark", "summarize_hil_trials"]

#: The status of a trial whose vehicle would not connect or launch (a LinkError before the mission).
LAUNCH_FAILED = "LAUNCH_FAILED"
#: A flight with its state stream cut must hover or land within this time, seconds.
STOP_LIMIT_S = 0.5


def hil_trial(seed: int, config: HilConfig) -> dict:
    """One trial at `seed` (the config's other settings); a JSON-ready record."""
    from dataclasses import replace

    t0 = time.perf_counter()
    try:
        result = fly_hil_mission(replace(config, seed=seed))
    except LinkError as exc:  # the vehicle would not launch over the impaired link: a failed trial, not a crash
        return {"seed": seed, "wall_s": time.perf_counter() - t0, "status": LAUNCH_FAILED, "reason": str(exc),
                "success": False, "runtime": {"failsafe_events": [], "timing": {}}, "peer": None,
                "median_cmd_latency_ms": None, "stopped_after_cut_s": None, "cmd_latencies_ms": []}
    return {"seed": seed, "wall_s": time.perf_counter() - t0, **result.summary(),
            "cmd_latencies_ms": result.cmd_latencies_ms}


def run_hil_benchmark(config: HilConfig, trials: int, first_seed: int = 0, workers: int = 1, on_result=None) -> dict:
    """Run `trials` HIL missions; the JSON object of ``gapflyt bench hil``.

    Keys: ``vehicle``, ``trials``, ``seeds``, ``speed_mps``, ``latency_ms``,
    ``jitter_ms``, ``loss``, ``success_rate``, ``ci95``, ``failures`` (counted
    by ExitStatus name), ``failsafe_triggers`` (count by reason, and
    ``trials_with_failsafe``), ``median_cmd_latency_ms`` (command-to-peer
    latency the adapter adds, the emulated delay taken off), ``state_cut``
    (with ``cut_state_after_s``: stop times and how many stayed within 0.5 s),
    ``wall_s``, ``machine``, ``per_trial``.
    """
    seeds = seed_list(first_seed, trials)
    t0 = time.perf_counter()
    results = run_trials(functools.partial(hil_trial, config=config), seeds, workers=workers, on_result=on_result)
    return summarize_hil_trials(results, config, time.perf_counter() - t0)


def summarize_hil_trials(results: list[dict], config: HilConfig, wall_s: float) -> dict:
    """The benchmark's JSON object from the trials' records."""
    n = len(results)
    wins = sum(r["success"] for r in results)
    failures = Counter(r["status"] for r in results if not r["success"])
    reasons = Counter(e["reason"] for r in results for e in r["runtime"]["failsafe_events"])
    with_failsafe = sum(bool(r["runtime"]["failsafe_events"]) for r in results)
    latencies = [x for r in results for x in r["cmd_latencies_ms"]]
    summary = {
        "vehicle": config.vehicle, "trials": n, "seeds": [r["seed"] for r in results], "speed_mps": config.speed_mps,
        "latency_ms": config.latency_ms, "jitter_ms": config.jitter_ms, "loss": config.loss,
        "success_rate": wins / n if n else None, "ci95": list(wilson_interval(wins, n)) if n else None,
        "failures": dict(failures),
        "failsafe_triggers": {"by_reason": dict(reasons), "trials_with_failsafe": with_failsafe,
                              "rate": with_failsafe / n if n else None},
        "median_cmd_latency_ms": statistics.median(latencies) if latencies else None,
        "cmd_latency_samples": len(latencies), "loop_timing": _loop_timing(results),
        "wall_s": wall_s, "machine": machine_record(),
        "per_trial": [{k: v for k, v in r.items() if k != "cmd_latencies_ms"} for r in results],
    }
    if config.cut_state_after_s is not None:
        stops = [r["stopped_after_cut_s"] for r in results]
        summary["state_cut"] = {
            "cut_state_after_s": config.cut_state_after_s, "stop_times_s": stops,
            "max_stop_s": max((s for s in stops if s is not None), default=None),
            "stopped_within_0_5_s": sum(s is not None and s <= STOP_LIMIT_S for s in stops),
            "continued_on_stale_state": sum(s is None or s > STOP_LIMIT_S for s in stops),
        }
    return summary


def _loop_timing(results: list[dict]) -> dict:
    """Over the trials: the real-time loop's control period (longest, 95th percentile), frame age and scan analysis."""
    def values(path):
        out = []
        for r in results:
            v = r["runtime"].get("timing", {})
            for key in path:
                v = v.get(key) if isinstance(v, dict) else None
            if v is not None:
                out.append(float(v))
        return out

    def median(path):
        v = values(path)
        return statistics.median(v) if v else None

    return {"control_period_p95_ms_median": median(("control_period", "p95_ms")),
            "control_period_max_ms_max": max(values(("control_period", "max_ms")), default=None),
            "frame_age_median_ms_median": median(("frame_age", "median_ms")),
            "scan_analysis_max_ms_median": median(("frame_work", "active scan", "max_ms")),
            "frames_skipped_median": median(("frames_skipped",)), "frames_missing_median": median(("frames_missing",))}


def measure_stick_gain(levels_pct=(20, 40, 60, 80), hold_s: float = 3.0) -> dict:
    """Step responses of the loopback Tello (rotorpy behind the SDK): the m/s → stick % gain and the time constant.

    For each stick level the pitch stick steps from 0 and is held
    `hold_s`; the steady speed is the mean of the last second; the time
    constant is the time to 63 % of it. The gain is the least-squares slope
    of stick percent over steady speed. The steps fly backwards, away from
    the scene's wall (a forward step of a few metres would end on it).
    """
    from gapflyt.hil.peer_base import PeerConfig
    from gapflyt.hil.peer_process import PeerProcess
    from gapflyt.hil.tello_peer import TelloPeerConfig
    from gapflyt.hil.world import SimulatedWorld, WorldConfig
    from gapflyt.links import StreamConfig, TelloConfig, TelloVehicle

    rows = []
    for level in levels_pct:
        world = functools.partial(SimulatedWorld, WorldConfig(seed=0))
        with PeerProcess("tello", TelloPeerConfig(peer=PeerConfig(takeoff_height_m=1.0)), world_factory=world) as peer:
            client = TelloConfig(address="127.0.0.1", command_port=peer.ports["command"], local_host="127.0.0.1",
                                 state_port=0, video_port=None, takeoff_timeout_s=10.0)
            with TelloVehicle(client, StreamConfig(connect_timeout_s=10.0)) as vehicle:
                vehicle.connect()
                vehicle.launch(1.0)
                vehicle.hover()
                time.sleep(0.5)
                t0 = time.monotonic()
                vehicle.send_velocity(-level / vehicle.config.stick_gain_pct_per_mps, 0.0, 0.0)
                samples = []
                while time.monotonic() - t0 < hold_s:
                    estimate = vehicle.state()
                    samples.append((time.monotonic() - t0, -float(estimate.velocity @ estimate.rotation[:, 0])))
                    time.sleep(0.01)
                vehicle.hover()
                vehicle.land()
        t, v = np.array(samples).T
        steady = float(np.mean(v[t >= hold_s - 1.0]))
        reached = t[v >= 0.632 * steady]
        rows.append({"stick_pct": level, "steady_speed_mps": steady,
                     "time_constant_s": float(reached[0]) if len(reached) else None})
    speeds = np.array([r["steady_speed_mps"] for r in rows])
    sticks = np.array([r["stick_pct"] for r in rows], dtype=float)
    gain = float(speeds @ sticks / (speeds @ speeds))
    return {"rows": rows, "gain_pct_per_mps": gain, "machine": machine_record()}
