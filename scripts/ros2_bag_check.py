#!/usr/bin/env python3
"""Read a run's recording.mcap as a ROS 2 bag with the `rosbags` package and check its
/joint_states and /effort_command against the run's recording.csv, value for value.

    pip install rosbags==0.11.9
    python3 scripts/ros2_bag_check.py out/run/recording.mcap out/run/recording.csv

Prints one JSON line (topics with their types and counts, the first message's frame and names)
then `identical: ...`; exits 1 with a MISMATCH line per problem. Floats are compared as bits:
the CSV writes the shortest text that reads back to the same double.
"""

import argparse
import csv
import json
import struct
import sys
from pathlib import Path

from rosbags.highlevel import AnyReader


def bits(x):
    return struct.unpack("<Q", struct.pack("<d", float(x)))[0]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bag")
    ap.add_argument("csv")
    a = ap.parse_args()
    with open(a.csv, newline="") as f:
        rows = list(csv.DictReader(f))
    states, commands, info = [], [], {}
    with AnyReader([Path(a.bag)]) as r:
        info["topics"] = {c.topic: [c.msgtype, c.msgcount] for c in r.connections}
        wanted = [c for c in r.connections if c.topic in ("/joint_states", "/effort_command")]
        for c, t, raw in r.messages(connections=wanted):
            m = r.deserialize(raw, c.msgtype)
            if c.topic == "/joint_states":
                stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                states.append((t, stamp, m))
            else:
                commands.append(m)
    problems = []
    if states:
        m = states[0][2]
        info["frame_id"] = m.header.frame_id
        info["names"] = list(m.name)
    info["joint_states"] = len(states)
    info["effort_command"] = len(commands)
    print(json.dumps(info))
    # Every CSV row has its state; a row with torque_present = 0 has no command.
    with_torque = [row for row in rows if row["torque_present"] == "1"]
    if len(states) != len(rows):
        problems.append(f"{len(states)} joint states for {len(rows)} CSV rows")
    if len(commands) != len(with_torque):
        problems.append(f"{len(commands)} commands for {len(with_torque)} rows with a torque")
    # header.stamp is the tick's time on the stack's grid: the first stamp plus the simulated time.
    ns = lambda t: round(float(t) * 1e9)
    for (t, stamp, m), row in zip(states, rows):
        want = states[0][1] - ns(rows[0]["t"]) + ns(row["t"])
        if stamp != want:
            problems.append(f"tick {row['tick']}: header.stamp {stamp} != {want} (t = {row['t']} s)")
        for j in (0, 1):
            for field, col in (
                ("position", "q"),
                ("velocity", "qd"),
                ("effort", "tau_applied"),
            ):
                name = f"{col}{j + 1}" if col != "tau_applied" else f"tau_applied{j + 1}_prev"
                if bits(getattr(m, field)[j]) != bits(row[name]):
                    problems.append(
                        f"tick {row['tick']}: {field}[{j}] {getattr(m, field)[j]!r} != {name} {row[name]}"
                    )
    for m, row in zip(commands, with_torque):
        for j in (0, 1):
            if bits(m.data[j]) != bits(row[f"tau{j + 1}"]):
                problems.append(f"tick {row['tick']}: data[{j}] {m.data[j]!r} != tau{j + 1}")
    for p in problems[:20]:
        print(f"MISMATCH {p}")
    if problems:
        sys.exit(1)
    print(
        f"identical: {len(states)} joint states and {len(commands)} commands equal {a.csv}"
    )


if __name__ == "__main__":
    main()
