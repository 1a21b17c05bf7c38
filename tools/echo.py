#!/usr/bin/env python3
"""`ros2 topic echo` for machines without ros2cli (there is no ros2cli wheel on PyPI): prints the
node's messages as YAML documents, like `ros2 topic echo` does.

    source target/pyenv/bin/activate
    source target/pyenv/msg_ws/install/local_setup.bash     # wheel_rail_msgs (tests/python/setup_env.sh)
    python tools/echo.py /wheel_rail/status --count 3
    python tools/echo.py /wheel_rail/axle_box/imu --field linear_acceleration.z

Arrays longer than --max-items are shortened (`ros2 topic echo` prints them in full; --max-items 0
does too).
"""

import argparse
import importlib

import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

TYPES = {
    "signals": "wheel_rail_msgs/msg/SignalChunk",
    "imu": "sensor_msgs/msg/Imu",
    "contact_force": "geometry_msgs/msg/WrenchStamped",
    "speed": "std_msgs/msg/Float64",
    "speed_cmd": "std_msgs/msg/Float64",
    "status": "wheel_rail_msgs/msg/SimulationStatus",
    "defect": "wheel_rail_msgs/msg/PolygonalDefect",
    "rosout": "rcl_interfaces/msg/Log",
}


def message_class(name):
    package, _, type_name = name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), type_name)


def to_yaml(value, indent, max_items):
    pad = "  " * indent
    if hasattr(value, "get_fields_and_field_types"):
        lines = []
        for field in value.get_fields_and_field_types():
            v = getattr(value, field)
            if hasattr(v, "get_fields_and_field_types"):
                lines.append(f"{pad}{field}:\n{to_yaml(v, indent + 1, max_items)}")
            else:
                lines.append(f"{pad}{field}: {to_yaml(v, indent + 1, max_items)}")
        return "\n".join(lines)
    if isinstance(value, (list, tuple)) or hasattr(value, "tolist"):
        items = list(value.tolist() if hasattr(value, "tolist") else value)
        shown = items if max_items == 0 else items[:max_items]
        more = f", ... ({len(items)} items)" if len(shown) < len(items) else ""
        return "[" + ", ".join(repr(x) for x in shown) + more + "]"
    if isinstance(value, str):
        return repr(value)
    return str(value)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("topic")
    p.add_argument("--type", help="package/msg/Type (default: from the topic name)")
    p.add_argument("--count", type=int, default=0, help="stop after this many messages (0: never)")
    p.add_argument("--field", help="print only this field (dotted path)")
    p.add_argument("--max-items", type=int, default=8)
    a = p.parse_args()
    type_name = a.type or TYPES.get(a.topic.rstrip("/").rsplit("/", 1)[-1])
    if type_name is None:
        p.error(f"unknown topic {a.topic}: give --type package/msg/Type")
    rclpy.init()
    node = Node("wheelrail_echo")
    seen = [0]

    def show(msg):
        if a.count and seen[0] >= a.count:
            return
        if a.field:
            for part in a.field.split("."):
                msg = getattr(msg, part)
            print(to_yaml(msg, 0, a.max_items) if hasattr(msg, "get_fields_and_field_types") else msg)
        else:
            print(to_yaml(msg, 0, a.max_items))
            print("---")
        seen[0] += 1

    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    node.create_subscription(message_class(type_name), a.topic, show, qos)
    # The events executor keeps up with the 1 kHz topics (`rclpy.spin_once` rebuilds a wait
    # set per message: a whole core at ~2000 messages/s, and it falls behind).
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while a.count == 0 or seen[0] < a.count:
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
