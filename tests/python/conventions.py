#!/usr/bin/env python3
"""The wheelrail node as any ROS 2 node, seen from rclpy: its remapped name and topics in the
graph, its parameters through rclpy's parameter client (list, get, describe, set, refusals,
/parameter_events), /clock and sim time, ~/pause, ~/reset and /diagnostics.

The node runs paced at 1x under `--ros-args -r __ns:=/train1 -r __node:=sim1 -r status:=health
-r ~/reset:=~/restart -p speed:=55.0 --params-file` (the file turns the sensor model on).
Writes what it saw as JSON; the Rust test (tests/node.rs) makes the assertions.
"""

import argparse
import json
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterEvent
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger
from wheel_rail_msgs.msg import SimulationStatus


def ns_of(t):
    return t.sec * 1_000_000_000 + t.nanosec


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--out", required=True)
    a = p.parse_args()
    rclpy.init()
    peer = Node("conventions_peer")
    sim_clock = Node("sim_time_peer", parameter_overrides=[Parameter("use_sim_time", value=True)])
    ex = SingleThreadedExecutor()
    ex.add_node(peer)
    ex.add_node(sim_clock)
    got = {"clock": [], "status": [], "diagnostics": [], "events": []}

    def now():
        return time.monotonic()

    peer.create_subscription(Clock, "/clock", lambda m: got["clock"].append((now(), ns_of(m.clock))),
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
    peer.create_subscription(
        SimulationStatus, "/train1/health",
        lambda m: got["status"].append((now(), m.chunk_index, m.sim_time, m.target_speed, ns_of(m.header.stamp))), 10)
    peer.create_subscription(
        DiagnosticArray, "/diagnostics",
        lambda m: got["diagnostics"].append({
            "t": now(),
            "status": [{"level": int.from_bytes(s.level, "little") if isinstance(s.level, bytes) else int(s.level),
                        "name": s.name, "message": s.message, "hardware_id": s.hardware_id,
                        "keys": [kv.key for kv in s.values]} for s in m.status]}), 10)
    peer.create_subscription(
        ParameterEvent, "/parameter_events",
        lambda m: got["events"].append({"node": m.node, "changed": [
            (c.name, c.value.double_value) for c in m.changed_parameters]}), 100)
    speed_cmd = peer.create_publisher(Float64, "/train1/speed_cmd", 10)

    def spin_for(seconds):
        end = now() + seconds
        while now() < end:
            ex.spin_once(timeout_sec=0.02)

    def wait(future, timeout=10.0):
        ex.spin_until_future_complete(future, timeout_sec=timeout)
        assert future.done(), "no answer in time"
        return future.result()

    def spin_until(cond, timeout):
        end = now() + timeout
        while now() < end and not cond():
            ex.spin_once(timeout_sec=0.02)
        return cond()

    out = {}
    # 1. The node in the graph, under its remapped name and namespace.
    out["in_graph"] = spin_until(lambda: ("sim1", "/train1") in peer.get_node_names_and_namespaces(), 60)
    out["nodes"] = peer.get_node_names_and_namespaces()
    out["health_publishers"] = 0
    spin_until(lambda: peer.count_publishers("/train1/health") > 0, 20)
    out["health_publishers"] = peer.count_publishers("/train1/health")
    out["status_publishers"] = peer.count_publishers("/train1/status")

    # 2. Parameters.
    client = AsyncParameterClient(peer, "/train1/sim1")
    out["services"] = client.wait_for_services(timeout_sec=20.0)
    listed = wait(client.list_parameters())
    out["names"] = list(listed.result.names)
    values = wait(client.get_parameters(["speed", "imu.sensor.enabled", "sample_rate", "nope"])).values
    out["get"] = {"speed": values[0].double_value, "sensor": values[1].bool_value,
                  "sample_rate": values[2].double_value, "nope_type": values[3].type}
    described = wait(client.describe_parameters(["speed", "sample_rate"])).descriptors
    d = described[0]
    out["describe_speed"] = {"type": d.type, "description": d.description, "read_only": d.read_only,
                             "range": [(r.from_value, r.to_value) for r in d.floating_point_range]}
    out["describe_sample_rate_read_only"] = described[1].read_only

    def set_one(param):
        r = wait(client.set_parameters([param])).results[0]
        return {"successful": r.successful, "reason": r.reason}

    out["set_speed_40"] = set_one(Parameter("speed", Parameter.Type.DOUBLE, 40.0))
    out["target_followed"] = spin_until(lambda: any(s[3] == 40.0 for s in got["status"]), 5)
    out["set_speed_1000"] = set_one(Parameter("speed", Parameter.Type.DOUBLE, 1000.0))
    out["set_speed_string"] = set_one(Parameter("speed", Parameter.Type.STRING, "fast"))
    out["set_sample_rate"] = set_one(Parameter("sample_rate", Parameter.Type.DOUBLE, 10000.0))
    out["set_undeclared"] = set_one(Parameter("bogus", Parameter.Type.DOUBLE, 1.0))
    out["speed_after_refusals"] = wait(client.get_parameters(["speed"])).values[0].double_value
    # A speed on the topic: the parameter follows.
    speed_cmd.publish(Float64(data=30.0))
    spin_until(lambda: any(("speed", 30.0) in e["changed"] for e in got["events"]), 5)
    out["speed_after_topic"] = wait(client.get_parameters(["speed"])).values[0].double_value
    out["events"] = [e for e in got["events"] if e["node"] == "/train1/sim1"]

    # 3. /clock and sim time: the node's stamps are "now" for a use_sim_time peer.
    spin_until(lambda: len(got["clock"]) > 10 and len(got["status"]) > 3, 10)
    lag = []
    for _ in range(5):
        n0 = len(got["status"])
        spin_until(lambda: len(got["status"]) > n0, 2)
        stamp = got["status"][-1][4]
        lag.append((sim_clock.get_clock().now().nanoseconds - stamp) / 1e9)
    out["sim_time_minus_status_stamp"] = lag
    clocks = [c[1] for c in got["clock"]]
    out["clock_monotonic"] = all(b >= a for a, b in zip(clocks, clocks[1:]))
    out["clock_messages"] = len(clocks)

    # 4. Pause and resume.
    pause = peer.create_client(SetBool, "/train1/sim1/pause")
    out["pause_service"] = pause.wait_for_service(timeout_sec=10.0)
    r = wait(pause.call_async(SetBool.Request(data=True)))
    out["pause"] = {"success": r.success, "message": r.message}
    t_paused = now()
    spin_for(0.3)
    last_clock_before = got["clock"][-1][1]
    n_clock, n_status = len(got["clock"]), len(got["status"])
    spin_for(1.5)
    out["clock_during_pause"] = len(got["clock"]) - n_clock
    out["status_during_pause"] = len(got["status"]) - n_status
    out["diagnostics_paused"] = any(
        d["t"] > t_paused and d["status"] and d["status"][0]["message"] == "paused" for d in got["diagnostics"])
    r = wait(pause.call_async(SetBool.Request(data=False)))
    out["resume"] = {"success": r.success, "message": r.message}
    n_clock = len(got["clock"])
    spin_until(lambda: len(got["clock"]) > n_clock, 5)
    out["clock_step_over_pause_s"] = (got["clock"][n_clock][1] - last_clock_before) / 1e9 if len(
        got["clock"]) > n_clock else None

    # 5. Reset, remapped to ~/restart: time and chunk index go on.
    unmapped = peer.create_client(Trigger, "/train1/sim1/reset")
    reset = peer.create_client(Trigger, "/train1/sim1/restart")
    out["reset_service"] = reset.wait_for_service(timeout_sec=10.0)
    # The pause service was found long ago: discovery is done, so 1 s settles it.
    out["reset_at_unmapped_name"] = unmapped.wait_for_service(timeout_sec=1.0)
    before = got["status"][-1]
    r = wait(reset.call_async(Trigger.Request()))
    out["reset"] = {"success": r.success, "message": r.message}
    spin_for(1.0)
    after = got["status"][-1]
    out["chunks_over_reset"] = [before[1], after[1]]
    out["sim_time_over_reset"] = [before[2], after[2]]

    # 6. Diagnostics.
    spin_until(lambda: len(got["diagnostics"]) >= 2, 5)
    out["diagnostics"] = got["diagnostics"][-3:]
    out["diagnostics_count"] = len(got["diagnostics"])

    with open(a.out, "w") as f:
        json.dump(out, f, indent=1)
    peer.destroy_node()
    sim_clock.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
