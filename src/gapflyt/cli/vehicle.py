"""Real vehicles from the command line: ``gapflyt hil``, ``gapflyt bench hil`` and ``gapflyt fly --vehicle``.

``gapflyt fly --vehicle tello --address 192.168.10.1`` flies the mission on
a real Tello (``--vehicle mavlink --address udpin:0.0.0.0:14540``: PX4 or
ArduPilot through a companion computer); without ``--address`` it flies the
same command line against the loopback peer (HIL, with ``--latency-ms`` and
``--loss``); ``--dry-run`` prints the commands and sends nothing.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape

from gapflyt._shared.jsonio import write_json
from gapflyt.cli._common import (
    EXIT_MISSION_FAILED,
    JsonOutOption,
    console,
    exit_status_on_error,
    fail,
    output_folder,
    progress_bar,
)

__all__ = ["bench_hil", "fly_vehicle", "hil", "parse_geofence"]

VehicleOption = Annotated[str, typer.Option(help="The link: tello or mavlink.")]
LatencyOption = Annotated[float, typer.Option(help="Loopback link: added one-way delay of every datagram, ms.")]
JitterOption = Annotated[float, typer.Option(help="Loopback link: standard deviation of the delay, ms.")]
LossOption = Annotated[float, typer.Option(help="Loopback link: probability a datagram is lost, in [0, 1).")]
SpeedOption = Annotated[float, typer.Option(help="Forward speed of the approach, m/s.")]


def parse_geofence(text: str | None):
    """``"xmin,ymin,zmin,xmax,ymax,zmax"`` (odometry frame, metres) → :class:`~gapflyt.links.Geofence`; None passes."""
    from gapflyt.errors import InvalidInputError
    from gapflyt.links import Geofence

    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 6:
        raise InvalidInputError(f"--geofence must be six numbers xmin,ymin,zmin,xmax,ymax,zmax in metres, got {text!r}")
    return Geofence(tuple(values[:3]), tuple(values[3:]))


def _hil_config(vehicle: str, seed: int, speed: float, latency_ms: float, jitter_ms: float, loss: float,
                failsafe=None, cut_state_after_s: float | None = None):
    from gapflyt.hil.mission import HilConfig
    from gapflyt.links import FailsafeConfig

    with exit_status_on_error():
        return HilConfig(vehicle=vehicle, seed=seed, speed_mps=speed, latency_ms=latency_ms, jitter_ms=jitter_ms,
                         loss=loss, failsafe=failsafe or FailsafeConfig(), cut_state_after_s=cut_state_after_s)


def _print_hil(summary: dict) -> None:
    run, peer = summary["runtime"], summary["peer"]
    lines = [
        f"outcome: {summary['status']}: {summary['reason']}",
        f"onboard: {run['status']} ({run['detail']}); {run['scans']} scan(s), {run['redetections']} re-detection(s)",
        f"judge: {peer['verdict']}, min clearance {peer['min_clearance_m']}, speed at the wall "
        f"{peer['crossing_speed_mps']}",
        f"frames: {run['frames_received']} received, {run['frames_used']} used; stale ticks {run['stale_ticks']}",
        f"failsafes: {', '.join(e['reason'] for e in run['failsafe_events']) or 'none'}",
        f"median command-to-peer latency added by the adapter: {summary['median_cmd_latency_ms']} ms",
    ]
    for line in lines:
        console.print(escape(line), highlight=False)


def hil(
    vehicle: VehicleOption = "tello",
    seed: Annotated[int, typer.Option(help="Seed of the scene, the camera noise and the link's impairment.")] = 0,
    speed: SpeedOption = 2.5,
    latency_ms: LatencyOption = 0.0,
    jitter_ms: JitterOption = 0.0,
    loss: LossOption = 0.0,
    out: Annotated[Path, typer.Option(help="Folder for hil.json.")] = Path("gapflyt-hil"),
) -> None:
    """Fly one mission hardware-in-the-loop: the real Tello or MAVLink client against a loopback peer.

    The peer (127.0.0.1) flies the rotorpy model, renders the onboard camera
    and streams it back over the link; the mission runs in real time. Exit
    status 0 when the judge saw the vehicle pass through the gap, 1
    otherwise, 2 on bad input.
    """
    from gapflyt.hil.mission import fly_hil_mission

    config = _hil_config(vehicle, seed, speed, latency_ms, jitter_ms, loss)
    output_folder(out)
    with exit_status_on_error():
        result = fly_hil_mission(config)
    summary = {"vehicle": vehicle, "seed": seed, "speed_mps": speed, "latency_ms": latency_ms, "loss": loss,
               **result.summary()}
    write_json(out / "hil.json", summary)
    _print_hil(summary)
    console.print(escape(f"wrote {out / 'hil.json'}"), highlight=False)
    if not result.success:
        raise typer.Exit(EXIT_MISSION_FAILED)


def bench_hil(
    vehicle: VehicleOption = "tello",
    trials: Annotated[int, typer.Option(help="Number of seeded trials.")] = 50,
    speed: SpeedOption = 2.5,
    latency_ms: LatencyOption = 40.0,
    jitter_ms: JitterOption = 0.0,
    loss: LossOption = 0.02,
    workers: Annotated[int, typer.Option(help="Parallel trials (each needs about two cores in real time).")] = 1,
    first_seed: Annotated[int, typer.Option(help="Seed of the first trial; trials use consecutive seeds.")] = 0,
    cut_state_after: Annotated[Optional[float], typer.Option(
        help="Stop the peer's state stream this many seconds into each mission (the stale-state test).")] = None,
    json_path: JsonOutOption = None,
) -> None:
    """HIL missions over one adapter: success rate, failures by exit status, failsafe triggers, command latency."""
    from gapflyt.bench.hil import run_hil_benchmark

    if trials < 1 or workers < 1:
        fail("--trials and --workers must be at least 1")
    config = _hil_config(vehicle, first_seed, speed, latency_ms, jitter_ms, loss, cut_state_after_s=cut_state_after)
    t0 = time.perf_counter()
    with progress_bar(f"hil {vehicle}", trials) as advance, exit_status_on_error():
        result = run_hil_benchmark(config, trials, first_seed, workers, on_result=advance)
    lo, hi = result["ci95"]
    console.print(escape(
        f"{vehicle} at {speed:g} m/s, {latency_ms:g} ms, loss {loss:g}: success {result['success_rate'] * 100:.1f} % "
        f"(95 % CI {lo * 100:.1f}-{hi * 100:.1f} %) of {trials}; failures {result['failures'] or 'none'}; "
        f"failsafes {result['failsafe_triggers']}; median command latency added "
        f"{result['median_cmd_latency_ms']} ms; {time.perf_counter() - t0:.0f} s"), highlight=False)
    if "state_cut" in result:
        console.print(escape(f"state cut: {result['state_cut']}"), highlight=False)
    if json_path:
        write_json(json_path, result)


def _linked_vehicle(vehicle: str, address: str | None, dry_run: bool, failsafe):
    from gapflyt.links import MavlinkConfig, MavlinkVehicle, TelloConfig, TelloVehicle

    if vehicle == "tello":
        config = TelloConfig() if address is None else TelloConfig(address=address)
        return TelloVehicle(config, failsafe=failsafe, dry_run=dry_run)
    config = MavlinkConfig() if address is None else MavlinkConfig(url=address)
    return MavlinkVehicle(config, failsafe=failsafe, dry_run=dry_run)


def fly_vehicle(vehicle: str, address: str | None, dry_run: bool, geofence: str | None, max_speed: float,
                speed: float, seed: int, latency_ms: float, loss: float, out: Path) -> None:
    """``gapflyt fly --vehicle ...``: a real vehicle (``--address`` or ``--dry-run``), else the loopback peer."""
    from gapflyt.control.visual_servo import make_visual_servo
    from gapflyt.links import FailsafeConfig
    from gapflyt.links.errors import LinkError
    from gapflyt.mission.config import MissionConfig
    from gapflyt.mission.state_machine import GapFlytMission
    from gapflyt.runtime import MissionRuntime
    from gapflyt.vehicle.camera_mount import CameraMount

    if vehicle not in ("tello", "mavlink"):
        fail(f"--vehicle must be tello or mavlink, got {vehicle!r}")
    with exit_status_on_error():
        failsafe = FailsafeConfig(max_speed_mps=max_speed, geofence=parse_geofence(geofence))
        mission_config = MissionConfig(forward_speed_mps=speed)
    output_folder(out)
    if address is None and not dry_run:
        config = _hil_config(vehicle, seed, speed, latency_ms, 0.0, loss, failsafe)
        from gapflyt.hil.mission import fly_hil_mission

        with exit_status_on_error():
            result = fly_hil_mission(config, mission_config)
        summary = {"vehicle": vehicle, "address": "loopback peer", **result.summary()}
        write_json(out / "flight.json", summary)
        _print_hil(summary)
        if not result.success:
            raise typer.Exit(EXIT_MISSION_FAILED)
        return
    if latency_ms or loss:
        fail("--latency-ms and --loss impair the loopback link only: leave them out with --address or --dry-run")
    with exit_status_on_error("cannot fly the vehicle: "):
        link = _linked_vehicle(vehicle, address, dry_run, failsafe)
        mount = CameraMount()
        controller = make_visual_servo("cmd_vel", link.mass_kg, mission_config.max_tilt_deg)
        mission = GapFlytMission(mission_config, link, mount, controller)
        with link:
            try:
                result = MissionRuntime(link, mission).run()
            except LinkError as exc:
                fail(f"the {vehicle} link failed: {exc}")
    summary = {"vehicle": vehicle, "address": address, "dry_run": dry_run, **result.summary()}
    write_json(out / "flight.json", summary)
    console.print(escape(f"{result.status.name}: {result.status.value} ({result.detail}); "
                         f"failsafes {[e['reason'] for e in summary['failsafe_events']] or 'none'}; "
                         f"wrote {out / 'flight.json'}"), highlight=False)
    if result.status.name not in ("TRAVERSED",):
        raise typer.Exit(EXIT_MISSION_FAILED)


