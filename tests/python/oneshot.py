#!/usr/bin/env python3
"""A one-shot command, the way a script sends one: a fresh process publishes a speed and a
defect once, right after creating its (latched, transient-local) publishers, before any
subscriber can have matched, and stays up until the node's `status` confirms them
(`accepted_inputs` reaches --expect-accepted), then exits. The node must not lose them.

Measured here: the node's transient-local reader (rustdds) gets the kept sample of a Fast DDS
writer only after the writer's next periodic heartbeat (Fast DDS: every 3 s), so a sender
that exits right after `wait_for_all_acked` loses it. Waiting for the confirmation on
`status` is the robust recipe (README, "Sending commands from a script")."""

import argparse
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64
from wheel_rail_msgs.msg import PolygonalDefect, SimulationStatus


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--namespace", default="/wheel_rail")
    p.add_argument("--speed", type=float, required=True)
    p.add_argument("--order", type=int, required=True)
    p.add_argument("--amplitude", type=float, required=True)
    p.add_argument("--expect-accepted", type=int, required=True,
                   help="status.accepted_inputs once both commands are applied")
    p.add_argument("--timeout", type=float, default=15.0)
    a = p.parse_args()
    ns = a.namespace.rstrip("/")
    rclpy.init()
    node = Node("wheelrail_oneshot")
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    speed = node.create_publisher(Float64, f"{ns}/speed_cmd", latched)
    defect = node.create_publisher(PolygonalDefect, f"{ns}/defect", latched)
    matched_before = speed.get_subscription_count() + defect.get_subscription_count()
    speed.publish(Float64(data=a.speed))
    defect.publish(PolygonalDefect(orders=[a.order], amplitudes=[a.amplitude], phases=[0.0],
                                   wheel_radius=0.0))
    start = time.monotonic()
    accepted = [0]
    node.create_subscription(SimulationStatus, f"{ns}/status",
                             lambda m: accepted.__setitem__(0, m.accepted_inputs), 10)
    while time.monotonic() - start < a.timeout and accepted[0] < a.expect_accepted:
        rclpy.spin_once(node, timeout_sec=0.05)
    confirmed = accepted[0] >= a.expect_accepted
    print(f"published before matching: {matched_before == 0}; confirmed: {confirmed} "
          f"after {time.monotonic() - start:.1f} s", flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
