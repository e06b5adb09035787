"""Ctrl-C on the commands that run worker pools: quick exit 130, no orphans, a valid partial JSON.

Each test runs the real command in a subprocess with 2 workers, waits until
the workers are up and working, sends SIGINT and checks the exit time and
status, that every child process is gone, and the JSON it left (parsed
strictly: no NaN or Infinity).
"""

import json
import os
import signal
import subprocess
import sys
import time

import psutil
import pytest

pytestmark = pytest.mark.slow

#: From SIGINT to exit, seconds (the issue's bound).
EXIT_WITHIN_S = 2.0


def _strict_load(path):
    def refuse(token):
        raise ValueError(f"non-strict JSON token {token}")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)


def _status(process):
    try:
        return process.status()
    except psutil.NoSuchProcess:
        return None


def _interrupt(args, tmp_path, *, group: bool, settle_s: float = 1.5):
    """Run ``gapflyt ARGS``, SIGINT it once its workers run; (exit status, seconds to exit, child pids)."""
    cmd = [sys.executable, "-c", "from gapflyt.cli.app import main; main()", *args]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        parent = psutil.Process(proc.pid)
        deadline = time.monotonic() + 60
        workers = []
        while time.monotonic() < deadline and proc.poll() is None:
            workers = [c for c in parent.children(recursive=True) if "resource_tracker" not in " ".join(c.cmdline())]
            if len(workers) >= 2:
                break
            time.sleep(0.1)
        assert len(workers) >= 2, f"workers never started: {proc.communicate()[1].decode()[-2000:]}"
        time.sleep(settle_s)  # imports done, trials running
        children = parent.children(recursive=True)
        t0 = time.monotonic()
        if group:  # what Ctrl-C in a terminal does: the whole foreground group gets SIGINT
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    _, alive = psutil.wait_procs(children, timeout=1.0)
    # A zombie has exited (only its parent, gone too, could reap it; a container's init may not).
    running = [p for p in alive if _status(p) not in (psutil.STATUS_ZOMBIE, psutil.STATUS_DEAD, None)]
    assert not running, f"orphans left running: {[(p.pid, _status(p)) for p in running]}"
    return proc.returncode, elapsed, err.decode()


def _check_partial_benchmark(data: dict, requested: int):
    assert data["partial"] is True
    assert data["trials_requested"] == requested
    assert data["trials"] == len(data["per_trial"]) == len(data["seeds_done"]) < requested
    assert [r["seed"] for r in data["per_trial"]] == data["seeds_done"]


def test_sigint_stops_bench_detect(tmp_path):
    rc, elapsed, err = _interrupt(["bench", "detect", "--trials", "60", "--workers", "2", "--width", "144",
                                   "--height", "96", "--json", "out.json"], tmp_path, group=True)
    assert rc == 130, err
    assert elapsed < EXIT_WITHIN_S, err
    assert "Traceback" not in err and "interrupted" in err
    _check_partial_benchmark(_strict_load(tmp_path / "out.json"), 60)


def test_sigint_to_the_parent_alone_stops_bench_fly(tmp_path):
    rc, elapsed, err = _interrupt(["bench", "fly", "--trials", "12", "--workers", "2", "--json", "fly.json"],
                                  tmp_path, group=False)
    assert rc == 130, err
    assert elapsed < EXIT_WITHIN_S, err
    assert "Traceback" not in err
    _check_partial_benchmark(_strict_load(tmp_path / "fly.json"), 12)


def test_sigint_stops_report(tmp_path):
    rc, elapsed, err = _interrupt(["report", "--preset", "tiny", "--workers", "2", "--out", "rep"], tmp_path,
                                  group=True, settle_s=2.5)
    assert rc == 130, err
    assert elapsed < EXIT_WITHIN_S, err
    assert "Traceback" not in err
    data = _strict_load(tmp_path / "rep" / "results.json")
    assert data["partial"] is True
    assert isinstance(data["completed_cells"], list)
    assert not (tmp_path / "rep" / "report.html").exists()
