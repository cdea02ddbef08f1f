"""A process started again after a SIGKILL gets a running writer's samples at once: it has a participant id of its own.

Plain rclpy, no pam_arm node: a long-lived responder answers every ``probe_state`` sample on
``probe_command`` (reliable, volatile, like the control topics); a short-lived asker, started
:data:`ROUNDS` times in a row and SIGKILLed after each answer, publishes every 100 ms until the
first answer comes and prints how long that took. Both call ``use_discovery_profile`` as every
pam_arm process does. Checked by naming a copy of the profile without a participant id as the
user's profile file (Fast DDS then gives each asker the killed one's id and ports): every asker
after the first waited 1.6-3.3 s; the test failed.
"""
import os
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.ros

ROUNDS = 5
ANSWER_S = 1.2
"""Longest wait [s] of an asker for its first answer (measured here: 0.002-0.43 s on an id of its own)."""

COMMON = """
import sys, time
from pam_interfaces.runtime.discovery import use_discovery_profile
use_discovery_profile()
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy
from std_msgs.msg import Float64MultiArray
QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
rclpy.init()
"""
RESPONDER = COMMON + """
node = rclpy.create_node("responder")
pub = node.create_publisher(Float64MultiArray, "probe_command", 1000)
node.create_subscription(Float64MultiArray, "probe_state", pub.publish, QOS)
print("ready", flush=True)
rclpy.spin(node)
"""
ASKER = COMMON + """
node = rclpy.create_node("asker")
got = []
node.create_subscription(Float64MultiArray, "probe_command", lambda m: got.append(time.monotonic()), QOS)
pub = node.create_publisher(Float64MultiArray, "probe_state", 1000)
t0 = last = time.monotonic()
pub.publish(Float64MultiArray(data=[0.0]))
while not got and time.monotonic() - t0 < 10.0:
    if time.monotonic() - last >= 0.1:
        pub.publish(Float64MultiArray(data=[0.0]))
        last = time.monotonic()
    rclpy.spin_once(node, timeout_sec=0.01)
print(f"answered after {got[0] - t0 if got else -1.0:.3f} s", flush=True)
time.sleep(60)  # until SIGKILLed: no clean leave, as a crashed node
"""


def test_an_asker_started_again_after_a_sigkill_is_answered_at_once():
    responder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(RESPONDER)], stdout=subprocess.PIPE,
                                 text=True, env=dict(os.environ))
    waits = []
    try:
        assert responder.stdout.readline().strip() == "ready"
        for _ in range(ROUNDS):
            asker = subprocess.Popen([sys.executable, "-c", textwrap.dedent(ASKER)], stdout=subprocess.PIPE,
                                     text=True, env=dict(os.environ))
            try:
                line = asker.stdout.readline()  # bounded: the asker gives up after 10 s
            finally:
                asker.kill()
                asker.wait(timeout=30)
            assert line.startswith("answered after "), line
            waits.append(float(line.split()[2]))
    finally:
        responder.kill()
        responder.wait(timeout=30)
    print(f"first answers after {waits} s")
    assert 0.0 <= min(waits) and max(waits) <= ANSWER_S, waits
