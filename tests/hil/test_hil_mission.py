"""Whole missions hardware-in-the-loop over loopback: the real clients, the unchanged mission, a peer process.

Every peer binds 127.0.0.1; each flight is bounded by the mission's time
limit; the peer process is gone afterwards.
"""

from __future__ import annotations

import multiprocessing

import pytest
from typer.testing import CliRunner

from gapflyt.cli.app import app
from gapflyt.hil.mission import HilConfig, fly_hil_mission
from gapflyt.mission.status import ExitStatus

#: Statuses in which the vehicle ended hovering or landed by itself (no verdict needed).
STOPPED = (ExitStatus.STATE_STALE_HOVER, ExitStatus.LINK_LOST_LANDED)


def _no_peer_left():
    return not [p for p in multiprocessing.active_children() if p.name.startswith("gapflyt-")]


#: Seeds flown until one passes. A single real-time flight over the link passes most of the time, not
#: always (`gapflyt bench hil` measures the rate: BENCHMARKS.md); the test asks that the whole chain can
#: fly through the gap, and that no attempt ends without the peer's verdict or with a slow link. Five seeds:
#: on a clean link the Tello passed 6 of seeds 0-7 (2026-12-15), so three could all fail now and then.
HIL_ATTEMPT_SEEDS = (0, 1, 3, 4, 5)


@pytest.mark.slow
@pytest.mark.parametrize("vehicle", ["tello", "mavlink"])
def test_hil_mission_through_the_gap(vehicle):
    outcomes = []
    for seed in HIL_ATTEMPT_SEEDS:
        # Each seed passes in the simulator; here over the real link, in real time, with the peer judging.
        result = fly_hil_mission(HilConfig(vehicle=vehicle, seed=seed, speed_mps=2.5))
        assert _no_peer_left()
        assert result.status is not ExitStatus.OUT_OF_CONTROL, result.summary()
        assert result.cmd_latencies_ms and sorted(result.cmd_latencies_ms)[len(result.cmd_latencies_ms) // 2] < 5.0
        outcomes.append(result.status.name)
        if result.status is ExitStatus.PASSED_THROUGH_GAP:
            assert result.report["final"], result.summary()
            assert result.runtime.frames_used > 30
            return
    pytest.fail(f"no HIL flight through the gap over {vehicle} in {len(outcomes)} attempts: {outcomes}")


@pytest.mark.slow
@pytest.mark.parametrize("vehicle", ["tello", "mavlink"])
def test_cutting_the_state_stream_hovers_within_half_a_second(vehicle):
    result = fly_hil_mission(HilConfig(vehicle=vehicle, seed=3, speed_mps=2.5, latency_ms=40.0,
                                       cut_state_after_s=1.5))
    assert result.state_cut_s is not None
    if result.report["final"] and result.report["verdict"] != "PASSED":
        pytest.fail(f"crashed before the failsafe: {result.summary()}")
    if not result.report["final"]:
        assert result.status in STOPPED, result.summary()
        reasons = [e.reason.value for e in result.runtime.failsafe_events]
        assert "stale_state" in reasons
    assert result.stopped_after_cut_s is not None and result.stopped_after_cut_s <= 0.5, result.summary()
    assert _no_peer_left()


def test_fly_vehicle_rejects_bad_options_with_exit_2(tmp_path):
    runner = CliRunner()
    bad = runner.invoke(app, ["fly", "--vehicle", "bebop", "--out", str(tmp_path)])
    assert bad.exit_code == 2 and "tello or mavlink" in bad.output
    fence = runner.invoke(app, ["fly", "--vehicle", "tello", "--geofence", "0,0,0,1", "--out", str(tmp_path)])
    assert fence.exit_code == 2 and "geofence" in fence.output
    impaired = runner.invoke(app, ["fly", "--vehicle", "tello", "--address", "127.0.0.1", "--loss", "0.1",
                                   "--out", str(tmp_path)])
    assert impaired.exit_code == 2 and "loopback" in impaired.output
