#!/usr/bin/env python3
"""A real ROS 2 peer of the wheelrail node (rclpy on Fast DDS, from PyPI wheels).

Subscribes to every output of the node with default-style QoS (reliable, volatile, keep-last
10; 1000 for the 1 kHz topics), follows the node's simulated time through `status`, and at
given simulated times sends commands: a valid speed and defect from a separate one-shot
process (oneshot.py: publishes before any match, as a script would), then invalid ones from
its own default volatile publishers. Writes what it received as JSON; the Rust test
(tests/node.rs) does the analysis and the assertions.
"""

import argparse
import json
import math
import pathlib
import subprocess
import sys
import time

import rclpy
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import Log
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64
from wheel_rail_msgs.msg import DefectEvent, PolygonalDefect, SignalChunk, SimulationStatus, WheelDefect


def stamp_ns(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--namespace", default="/wheel_rail")
    p.add_argument("--out", required=True)
    p.add_argument("--command-at", type=float, default=2.5, help="sim time of the valid commands [s]")
    p.add_argument("--invalid-at", type=float, default=5.0, help="sim time of the invalid commands [s]")
    p.add_argument("--speed", type=float, default=40.0)
    p.add_argument("--order", type=int, default=8)
    p.add_argument("--amplitude", type=float, default=150e-6)
    p.add_argument("--end", type=float, required=True, help="sim time at which the node stops [s]")
    p.add_argument("--timeout", type=float, default=90.0, help="wall-clock limit [s]")
    a = p.parse_args()
    ns = a.namespace.rstrip("/")

    rclpy.init()
    node = Node("wheelrail_test_peer")
    got = {"signals": [], "imu": [], "contact_force": [], "speed": [], "status": [], "rosout": [],
           "events": [], "first_wall": {}}
    t0 = time.monotonic()

    def first(topic):
        # Wall time [s] since start-up at which each topic's first sample arrived: tells a late
        # match (discovery) from samples lost later.
        got["first_wall"].setdefault(topic, time.monotonic() - t0)

    def on_signals(m):
        first("signals")
        got["signals"].append({
            "chunk_index": m.chunk_index,
            "first_sample_index": m.first_sample_index,
            "stamp": stamp_ns(m.header),
            "sample_rate": m.sample_rate,
            "speed": m.speed,
            "position": m.position,
            "contact_force": list(m.contact_force),
            "in_contact": list(m.in_contact),
            "n": len(m.contact_force),
            "wheel_angle": list(m.wheel_angle),
            "revolution_pulse": list(m.revolution_pulse),
            "wheel_defect": list(m.wheel_defect),
        })

    def on_imu(m):
        first("imu")
        # How far this process lags behind the node (the stamps are wall-clock based): near
        # the deep queue's 1 s, samples start to be dropped.
        lag = time.time() - stamp_ns(m.header) * 1e-9
        got["imu_lag_max"] = max(got.get("imu_lag_max", 0.0), lag)
        got["imu"].append([stamp_ns(m.header), m.linear_acceleration.z,
                           m.orientation_covariance[0], m.header.frame_id])

    def on_wrench(m):
        first("contact_force")
        got["contact_force"].append([stamp_ns(m.header), m.wrench.force.z])

    def on_speed(m):
        got["speed"].append(m.data)

    def on_status(m):
        first("status")
        got["status"].append({
            "chunk_index": m.chunk_index, "sim_time": m.sim_time, "speed": m.speed,
            "target_speed": m.target_speed, "accepted": m.accepted_inputs,
            "refused": m.refused_inputs, "force_effective": m.force_effective,
            "overruns": m.overruns, "stamp": stamp_ns(m.header),
        })

    def on_event(m):
        got["events"].append({"stamp": stamp_ns(m.header), "kind": m.kind, "id": m.id,
                              "position": m.position, "wheel_angle": m.wheel_angle,
                              "revolution": m.revolution, "wheelset": m.wheelset})

    def on_log(m):
        got["rosout"].append({"name": m.name, "level": m.level, "msg": m.msg})

    default = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
    # The 1 kHz topics get a deeper queue (1 s): a Python process starved of CPU for more than
    # 10 ms would otherwise lose samples from a keep-last-10 queue (keep-last readers drop the
    # oldest unread samples, reliable or not).
    deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
    node.create_subscription(SignalChunk, f"{ns}/signals", on_signals, deep)
    node.create_subscription(Imu, f"{ns}/axle_box/imu", on_imu, deep)
    node.create_subscription(WrenchStamped, f"{ns}/contact_force", on_wrench, deep)
    node.create_subscription(Float64, f"{ns}/speed", on_speed, default)
    node.create_subscription(SimulationStatus, f"{ns}/status", on_status, default)
    node.create_subscription(DefectEvent, f"{ns}/defect_events", on_event, default)
    node.create_subscription(Log, "/rosout", on_log, QoSProfile(
        depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE))

    speed_default = node.create_publisher(Float64, f"{ns}/speed_cmd", default)
    defect_default = node.create_publisher(PolygonalDefect, f"{ns}/defect", default)
    wheel_default = node.create_publisher(WheelDefect, f"{ns}/wheel_defect", default)

    # rclpy's events executor: with `rclpy.spin_once` (a wait set rebuilt per message) this
    # process took a whole core for the ~2100 messages/s and lagged up to 1 s behind; on two
    # loaded cores it then dropped 20-45 % of the IMU samples. This one takes ~0.4 of a core.
    executor = EventsExecutor()
    executor.add_node(node)
    sent = {}
    start = time.monotonic()
    while time.monotonic() - start < a.timeout:
        executor.spin_once(timeout_sec=0.01)
        sim = got["status"][-1]["sim_time"] if got["status"] else -1.0
        if sim >= a.command_at and "valid" not in sent:
            oneshot = subprocess.Popen(
                [sys.executable, str(pathlib.Path(__file__).with_name("oneshot.py")),
                 "--namespace", ns, "--speed", str(a.speed), "--order", str(a.order),
                 "--amplitude", str(a.amplitude), "--expect-accepted", "3"],
                stdout=subprocess.PIPE, text=True)
            # A rounded flat (50 mm, 0.3 mm) from this process's own publisher, matched long ago.
            wheel_default.publish(WheelDefect(flat_lengths=[0.05], flat_depths=[0.3e-3],
                                              flat_starts=[0.0], flat_shapes=[0]))
            sent["valid"] = sim
        if sim >= a.invalid_at and "invalid" not in sent:
            speed_default.publish(Float64(data=math.nan))
            defect_default.publish(PolygonalDefect(
                orders=[3, 4], amplitudes=[1e-4], phases=[0.0, 0.0], wheel_radius=0.0))
            sent["invalid"] = sim
        if sim >= a.end - 0.051:
            break
    # Drain what is still in flight.
    drain = time.monotonic()
    while time.monotonic() - drain < 1.0:
        executor.spin_once(timeout_sec=0.01)
    got["oneshot"] = oneshot.communicate(timeout=10)[0].strip() if "valid" in sent else None
    got["sent"] = sent
    got["wall_time"] = time.monotonic() - start
    got["cpu_time"] = time.process_time()
    with open(a.out, "w") as f:
        json.dump(got, f)
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
