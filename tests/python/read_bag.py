#!/usr/bin/env python3
"""Reads a wheelrail bag with both independent readers and reports what they decoded.

- rosbags (AnyReader over the rosbag2 directory, with an EMPTY type store: every type,
  std_msgs included, is built from the schemas in the bag);
- mcap + mcap-ros2-support (each .mcap file on its own, decoded from its ros2msg schemas).

Prints JSON: per reader the error (if any), decode errors, counts per topic, and per topic
the counts of the messages logged at and after the end time metadata.yaml gives (a killed
bag's metadata may lag the file by its last commit); from rosbags the per-topic sequences the
Rust test checks (signals: first sample index and length; status: chunk index; imu: stamps)
and the values it compares with what a live peer received.
"""

import json
import pathlib
import sys

import yaml


def count_late(out, topic, log_time, end):
    """Counts a message logged at or after metadata.yaml's end time."""
    if log_time >= end:
        key = "at_end" if log_time == end else "after_end"
        out[key][topic] = out[key].get(topic, 0) + 1


def read_rosbags(bag, end):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out = {"error": None, "decode_errors": 0, "counts": {}, "at_end": {}, "after_end": {},
           "signals": [], "status": [],
           "imu": [], "speed_cmd": [], "defect": [], "rosout": []}
    try:
        with AnyReader([bag], default_typestore=get_typestore(Stores.EMPTY)) as reader:
            for conn, t, raw in reader.messages():
                out["counts"][conn.topic] = out["counts"].get(conn.topic, 0) + 1
                count_late(out, conn.topic, t, end)
                try:
                    m = reader.deserialize(raw, conn.msgtype)
                except Exception as e:  # noqa: BLE001 - counted and reported
                    out["decode_errors"] += 1
                    out.setdefault("first_decode_error", f"{conn.topic}: {e!r}")
                    continue
                topic = conn.topic.rsplit("/", 1)[-1]
                if topic == "signals":
                    out["signals"].append({
                        "chunk_index": int(m.chunk_index),
                        "wheelset": int(getattr(m, "wheelset", 1)),
                        "first_sample_index": int(m.first_sample_index),
                        "n": len(m.contact_force),
                        "contact_force": [float(x) for x in m.contact_force],
                    })
                elif topic == "status":
                    out["status"].append({"chunk_index": int(m.chunk_index),
                                          "accepted": int(m.accepted_inputs),
                                          "refused": int(m.refused_inputs)})
                elif topic == "imu":
                    s = m.header.stamp
                    out["imu"].append([s.sec * 1_000_000_000 + s.nanosec,
                                       float(m.linear_acceleration.z)])
                elif topic == "speed_cmd":
                    # JSON has no NaN: a refused NaN command is reported as null.
                    v = float(m.data)
                    out["speed_cmd"].append(None if v != v else v)
                elif topic == "defect":
                    out["defect"].append([int(x) for x in m.orders])
                elif topic == "rosout":
                    out["rosout"].append(m.msg)
    except Exception as e:  # noqa: BLE001 - the test reports it
        out["error"] = repr(e)
    return out


def read_mcap(bag, end):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = {"error": None, "decode_errors": 0, "counts": {}, "at_end": {}, "after_end": {},
           "files": [], "profile": None,
           "summary": None,
           "schemas": {}, "qos_in_channels": 0}
    try:
        for f in sorted(pathlib.Path(bag).glob("*.mcap")):
            out["files"].append(f.name)
            with open(f, "rb") as fh:
                reader = make_reader(fh, decoder_factories=[DecoderFactory()])
                out["profile"] = reader.get_header().profile
                try:
                    has_summary = reader.get_summary() is not None
                except Exception:  # noqa: BLE001 - no usable summary
                    has_summary = False
                out["summary"] = has_summary if out["summary"] is None else (out["summary"] and has_summary)
                for schema, channel, message, decoded in reader.iter_decoded_messages():
                    out["counts"][channel.topic] = out["counts"].get(channel.topic, 0) + 1
                    count_late(out, channel.topic, message.log_time, end)
                    out["schemas"][channel.topic] = [schema.name, schema.encoding,
                                                     channel.message_encoding]
                    if "offered_qos_profiles" in channel.metadata:
                        out["qos_in_channels"] += 1
                    if decoded is None:
                        out["decode_errors"] += 1
    except Exception as e:  # noqa: BLE001 - the test reports it
        out["error"] = repr(e)
    return out


def main():
    bag = pathlib.Path(sys.argv[1])
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    end = meta["starting_time"]["nanoseconds_since_epoch"] + meta["duration"]["nanoseconds"]
    result = {
        "metadata": {
            "version": meta["version"],
            "message_count": meta["message_count"],
            "counts": {t["topic_metadata"]["name"]: t["message_count"]
                       for t in meta["topics_with_message_count"]},
            "files": meta["relative_file_paths"],
        },
        "rosbags": read_rosbags(bag, end),
        "mcap": read_mcap(bag, end),
    }
    json.dump(result, sys.stdout, allow_nan=False)


if __name__ == "__main__":
    main()
