"""``pam-arm demo`` end to end at a shortened duration: real graph, recorder, report, table, figures."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

DURATION = 0.5
RATE_HZ = 1000.0


@pytest.mark.ros
@pytest.mark.slow
def test_demo_pipeline(tmp_path, config_dir):
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "pam_sim.cli", "demo", "--out", str(out), "--duration", str(DURATION),
         "--config", str(config_dir / "paper.yaml")],
        env=dict(os.environ), capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "t = " in proc.stdout and "Table 3 comparison" in proc.stdout and "paper afftsmc" in proc.stdout

    # the bags are ordinary rosbag2 files: read them with the stock typestore, not our code
    typestore = get_typestore(Stores.ROS2_JAZZY)
    steps = round(DURATION * RATE_HZ)
    for kind in ("afftsmc", "abftsmc"):
        with Reader(out / "bags" / kind) as reader:
            assert all(c.ext.offered_qos_profiles for c in reader.connections)
            stamps = set()
            for c, _, raw in reader.messages():
                if c.topic == "/joint_states":
                    stamp = typestore.deserialize_cdr(raw, c.msgtype).header.stamp
                    stamps.add(stamp.sec * 10**9 + stamp.nanosec)
            counts = {c.topic: c.msgcount for c in reader.connections}
        assert stamps == {round(k * 1e9 / RATE_HZ) for k in range(steps + 1)}, kind
        assert counts["/pressure_commands"] >= steps

    demo = json.loads((out / "demo.json").read_text())
    rows = {(r["controller"], r["scheme"]): r for r in demo["rows"]}
    for kind in ("afftsmc", "abftsmc"):
        ros, offline = rows[(kind, "ROS lockstep")], rows[(kind, "sampled")]
        # the lockstep graph reproduces the offline sampled-data loop of the same configuration
        np.testing.assert_allclose(ros["ise_deg2s"], offline["ise_deg2s"], rtol=0.01)
    metrics = json.loads((out / "ros_metrics.json").read_text())
    assert set(metrics) == {"AFFTSMC", "ABFTSMC"}
    assert metrics["AFFTSMC"]["timing_stamps"]["rate_hz"] == pytest.approx(RATE_HZ)
    assert {p.name for p in out.glob("ros_*.png")} >= {"ros_angles.png", "ros_errors.png", "ros_pressures.png", "ros_forces.png"}
