"""Smoke test of benchmarks/bridge_latency.py (no timing assertions: benchmarks are not tests)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path


def test_bench_bridge_times_paced_scans_from_the_robot_process(tmp_path: Path) -> None:
    out = tmp_path / "bridge.json"
    r = subprocess.run([sys.executable, "-m", "tb3nav", "bench", "bridge", "--n", "20", "--warmup", "5",
                        "--rate-hz", "50", "--throughput-s", "0.2", "--json", str(out)],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "timed by the robot process" in r.stdout and "scans at 50 Hz" in r.stdout
    data = json.loads(out.read_text())
    assert data["rate_hz"] == 50 and data["scan_bytes"] > 2000
    ours, base = data["round_trip_ms"]["tb3nav"], data["round_trip_ms"]["raw_zenoh_echo"]
    assert ours["n"] == 20 and base["n"] == 20, data["round_trip_ms"]  # every scan answered, both responders
    assert ours["p99"] >= ours["p50"] > 0 and base["p99"] >= base["p50"] > 0
    assert data["runtime_scan_to_cmd_us"]["n"] >= 20  # the runtime's own stats line was read
