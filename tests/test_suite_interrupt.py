"""A suite stopped by SIGTERM (kill, a job scheduler) ends as Ctrl-C does: exit 130, its worker
processes gone with it, every finished episode kept in the results file."""

import signal
import subprocess
import sys
import time
from pathlib import Path

from demo.run.records import read_records

REPO = Path(__file__).resolve().parents[1]


def _alive(pid: int) -> bool:
    status = Path(f"/proc/{pid}/status")
    try:
        return "State:\tZ" not in status.read_text()
    except OSError:
        return False


def test_a_terminated_suite_stops_its_workers_and_keeps_its_finished_episodes(tmp_path):
    scenario = tmp_path / "box_gmr_only.yaml"  # short and camera-free: GMR only, open loop
    scenario.write_text(
        f"extends: {REPO / 'scenarios/box_grasping/nominal.yaml'}\n"
        "name: box_gmr_only\nmonitor:\n  experts: [gmr]\nsupervisor:\n  type: none\n"
    )
    results = tmp_path / "r.jsonl"
    command = [sys.executable, "-m", "demo.cli.main", "suite", str(scenario), "--episodes", "8"]
    command += ["--workers", "2", "--results", str(results), "--out", str(tmp_path), "--quiet"]
    suite = subprocess.Popen(command, cwd=REPO, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300.0
    while time.monotonic() < deadline and not (results.exists() and results.read_text()):
        time.sleep(0.2)
    workers = subprocess.run(
        ["pgrep", "-P", str(suite.pid)], capture_output=True, text=True
    ).stdout.split()
    assert workers, "the suite runs worker processes"
    suite.send_signal(signal.SIGTERM)
    assert suite.wait(timeout=60) == 130
    assert "interrupted" in suite.stderr.read()
    time.sleep(1.0)
    assert not [pid for pid in map(int, workers) if _alive(pid)]
    finished = list(read_records(results))
    assert 1 <= len(finished) < 8 and not any(r.crashed for r in finished)
