#!/usr/bin/env python3
"""Read an n-joint run's ROS 2 bag (`supervisor robot sim --record FILE.mcap`) with the `rosbags`
package, an independent reader, and print what it found as one JSON object: per topic the
message count and type, the joint names, the first and last messages' values (repr, so
that a caller can compare them bit for bit), and the ground truth's messages (`truth`).

    pip install rosbags==0.11.9
    python3 scripts/robot_bag_check.py run.mcap
"""
import json
import sys
from pathlib import Path

from rosbags.highlevel import AnyReader


def main() -> int:
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    bag = Path(sys.argv[1])
    out = {"topics": {}}
    with AnyReader([bag]) as reader:
        for conn in reader.connections:
            out["topics"][conn.topic] = {"type": conn.msgtype, "count": 0}
        first = {}
        last = {}
        for conn, stamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            out["topics"][conn.topic]["count"] += 1
            if conn.topic == "/joint_states":
                row = {
                    "stamp_ns": stamp,
                    "header_ns": msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                    "name": list(msg.name),
                    "position": [repr(float(v)) for v in msg.position],
                    "velocity": [repr(float(v)) for v in msg.velocity],
                    "effort": [repr(float(v)) for v in msg.effort],
                }
            elif conn.msgtype == "std_msgs/msg/String":
                # The ground truth (/ftc/faults): one JSON object per message.
                row = {"stamp_ns": stamp, "data": json.loads(msg.data)}
                out.setdefault("truth", []).append(row)
            else:
                row = {
                    "stamp_ns": stamp,
                    "dim": [(d.label, d.size) for d in msg.layout.dim],
                    "data": [repr(float(v)) for v in msg.data],
                }
            first.setdefault(conn.topic, row)
            last[conn.topic] = row
        out["first"] = first
        out["last"] = last
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
