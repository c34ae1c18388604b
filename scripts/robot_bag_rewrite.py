#!/usr/bin/env python3
"""Rewrite an n-joint ROS 2 bag as another arm's driver would have logged it, with the `rosbags`
package (an independent writer): a rosbag2 directory with MCAP storage whose JointState lists
the joints in reverse order plus two gripper fingers, whose header stamps jitter by up to
JITTER_US around the period (the log time a fixed 300 us later), on other topic names. The
values themselves are copied unchanged, so a replay of the rewritten bag must diagnose exactly
what a replay of the original does.

    pip install rosbags==0.11.9
    python3 scripts/robot_bag_rewrite.py IN.mcap OUT_DIR [--jitter-us 50] [--drop K]
        [--joint-states /arm/joint_states] [--effort-command /arm/effort_command]

--drop K leaves joint state K out (a gap, which a replay must refuse). Prints the path of the
.mcap file written.
"""
import argparse
import sys
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("bag", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--jitter-us", type=int, default=50)
    p.add_argument("--drop", type=int, default=None)
    p.add_argument("--joint-states", default="/arm/joint_states")
    p.add_argument("--effort-command", default="/arm/effort_command")
    a = p.parse_args()
    ts = get_typestore(Stores.ROS2_HUMBLE)
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    import numpy as np

    with AnyReader([a.bag]) as reader, Writer(a.out, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        js = w.add_connection(a.joint_states, "sensor_msgs/msg/JointState", typestore=ts)
        ec = w.add_connection(a.effort_command, "std_msgs/msg/Float64MultiArray", typestore=ts)
        k = 0
        for conn, stamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/joint_states":
                this = k
                k += 1
                if this == a.drop:
                    continue
                # A deterministic jitter: -J, 0, +J, 0, ... microseconds.
                jitter = [-1, 0, 1, 0][this % 4] * a.jitter_us * 1000
                t = max(0, stamp + jitter)
                names = list(reversed(msg.name)) + ["panda_finger_joint1", "panda_finger_joint2"]
                tail = np.zeros(2)
                out = JointState(
                    header=Header(stamp=Time(sec=t // 1_000_000_000, nanosec=t % 1_000_000_000), frame_id=""),
                    name=names,
                    position=np.concatenate([msg.position[::-1], tail]),
                    velocity=np.concatenate([msg.velocity[::-1], tail]),
                    effort=np.concatenate([msg.effort[::-1], tail]),
                )
                w.write(js, t + 300_000, ts.serialize_cdr(out, "sensor_msgs/msg/JointState"))
            elif conn.topic == "/effort_command":
                w.write(ec, stamp + 300_000, ts.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray"))
    files = sorted(a.out.glob("*.mcap"))
    if len(files) != 1:
        print(f"expected one .mcap in {a.out}, found {files}", file=sys.stderr)
        return 1
    print(files[0])
    return 0


if __name__ == "__main__":
    sys.exit(main())
