"""A publisher and a subscriber in two processes exchange SuspensionSensors over DDS."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

PUBLISHER = textwrap.dedent("""
    import sys, time, rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
    from maglev_msgs.msg import SuspensionSensors
    rclpy.init()
    node = rclpy.create_node("test_publisher")
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_ALL)
    pub = node.create_publisher(SuspensionSensors, "/maglev/sensors", qos)
    deadline = time.monotonic() + 20.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    if pub.get_subscription_count() == 0:
        sys.exit("no subscriber matched")
    for k in range(50):
        m = SuspensionSensors(step=k, air_gap=[0.01 + 1e-6 * k, 0.02], magnet_acceleration=[float(k)],
                              body_acceleration=[-float(k), 0.5], guideway_deflection=[1e-3 * k])
        pub.publish(m)
    # stay until the subscriber has every sample (reliable: acknowledged), then leave
    if not pub.wait_for_all_acked(Duration(seconds=30.0)):
        sys.exit("the subscriber did not acknowledge the 50 samples within 30 s")
    node.destroy_node(); rclpy.shutdown()
""")

SUBSCRIBER = textwrap.dedent("""
    import json, sys, time, rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
    from maglev_msgs.msg import SuspensionSensors
    rclpy.init()
    node = rclpy.create_node("test_subscriber")
    got = []
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_ALL)
    node.create_subscription(SuspensionSensors, "/maglev/sensors",
        lambda m: got.append([m.step, list(m.air_gap), list(m.magnet_acceleration),
                              list(m.body_acceleration), list(m.guideway_deflection)]), qos)
    deadline = time.monotonic() + 30.0
    while len(got) < 50 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps(got))
    if len(got) < 50:
        sys.exit(f"received {len(got)} of the 50 samples within 30 s")
    node.destroy_node(); rclpy.shutdown()
""")


def test_two_processes_exchange_sensors(ros_domain: int, tmp_path: Path) -> None:
    env = dict(os.environ)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER], env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    pub = subprocess.Popen([sys.executable, "-c", PUBLISHER], env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    out, err = sub.communicate(timeout=60)
    pub_out, pub_err = pub.communicate(timeout=60)
    assert pub.returncode == 0, pub_err
    assert sub.returncode == 0, err
    got = json.loads(out)
    assert [g[0] for g in got] == list(range(50))
    for k, air_gap, mag, body, guide in got:
        assert air_gap == [0.01 + 1e-6 * k, 0.02]
        assert mag == [float(k)] and body == [-float(k), 0.5] and guide == [1e-3 * k]
