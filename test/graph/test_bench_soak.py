"""``bench/bench_soak.py --smoke``: the endurance benchmark's 10 s mode runs and its counts agree.

Every pressure command the controller published is in the bag, no gap in any publisher's
sequence numbers, and the split, compressed bag reads back in the stock rosbags reader with the
recorder's counts. Only counts are judged, never speed or memory (the benchmark reports those).

The states check fails without the discovery settings of the nodes' profile (checked by naming a
copy of the profile without its 30 initial announcements and its 0.5 s lease announcement, which
the nodes then use): the recorder then matched the simulator about 3 s late (548 and 598 states
before the match) in 2 of 4 runs. Without the initial announcements alone, the 0.5 s lease
announcement bounds the match at about 0.5 s (83 and 100 states, then 0). A check of a race: it
fails often, not always, without the fix.
"""
from pathlib import Path
import re
import subprocess
import sys

import pytest

pytest.importorskip("rclpy")

BENCH = Path(__file__).resolve().parents[2] / "bench" / "bench_soak.py"
LATE_MATCH_MESSAGES = 200  # 1 s at the smoke run's 200 Hz


@pytest.mark.slow
def test_the_soak_smoke_run_records_every_published_message():
    proc = subprocess.run([sys.executable, str(BENCH), "--smoke"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    values = dict(re.findall(r"^BENCH soak\.(\S+) (\S+) ", proc.stdout, re.M))
    # every message from the first the recorder could get on (a volatile writer matched a few ms after its
    # first messages gives none of those). The recorder matches a writer within about 0.15 s on a quiet
    # host and 0.16 s was seen on a loaded one; a missing discovery profile made it 3 s (600 messages).
    # The bound, 1 s of messages, keeps that failure and leaves room for a loaded host.
    for topic in ("pressure_commands", "joint_states"):
        published, early = int(values[f"{topic}_200hz_10s_published"]), int(values[f"{topic}_200hz_10s_before_match"])
        assert published > 0 and early <= LATE_MATCH_MESSAGES, proc.stdout
        assert int(values[f"{topic}_200hz_10s_in_bag"]) + early == published, proc.stdout
    assert int(values["recorder_200hz_10s_lost"]) == 0, proc.stdout
    assert int(values["bag_200hz_10s_files"]) >= 2, proc.stdout  # split every 4 s
    assert "(equal to the recorder's per-topic counts)" in proc.stdout, proc.stdout
    for name in ("trajectory_node", "controller_node", "sim_node", "recorder"):
        assert f"{name}_200hz_10s_rss_growth_mb" in values, proc.stdout
