#!/usr/bin/env python3
"""Load a run's recording.mcap with the official `mcap` reader into a table and plot one figure.

    pip install mcap==1.6.0
    python3 scripts/mcap_to_table.py out/run/recording.mcap --svg out/run/joints.svg
    python3 scripts/mcap_to_table.py out/run/recording.mcap --compare out/run/recording.csv

An n-joint run's recording (`supervisor robot run`, a ROS 2 bag) works the same way, its CDR
messages decoded with the `rosbags` package's type store (`pip install rosbags==0.11.9`): the
table has `tick`, `t`, and per joint j (1-based) `qj`, `qdj` (/joint_states position,
velocity), `effort_prevj` (its effort: what the drive delivered over the tick before) and
`tauj` (/effort_command), the columns of that run's recording.csv that the bag carries;
`--compare` checks those against the CSV (the references, α and safety mode are not in the bag).

The table has the columns of recording.csv, rebuilt from the channels through the file's
`csv_columns` metadata (column -> "topic path"); `table_to_pandas()` turns it into a DataFrame
when pandas is installed (it is not needed otherwise). The figure (joint angles against their
references) is written as SVG by the standard library, so no plotting package is needed.

A recording whose supervisor was killed has no footer: the streaming reader used here reads it
up to its last complete chunk and stops at the torn tail (reported as `complete: False`).
"""

import argparse
import csv
import json
import math
import sys

from mcap.exceptions import EndOfFile
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

TICK_TOPICS = ("/state", "/torque", "/fdi", "/gains")
# The n-joint bag's tick topics and their ROS 2 types (docs/INTERFACES.md).
ROBOT_TOPICS = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/effort_command": "std_msgs/msg/Float64MultiArray",
}


def read_mcap(path):
    """The JSON messages in file order, the metadata records, the attachments' names, whether the
    file is complete (has its footer), the JSON Schemas by topic and the count of each ROS 2
    (CDR) channel's messages."""
    schemas, channels, messages, metadata, attachments, ros2 = {}, {}, [], {}, [], {}
    cdr = {topic: [] for topic in ROBOT_TOPICS}
    complete = True
    with open(path, "rb") as f:
        try:
            for r in StreamReader(f, skip_magic=False).records:
                if isinstance(r, Schema):
                    schemas[r.id] = r
                elif isinstance(r, Channel):
                    channels[r.id] = r
                elif isinstance(r, Message):
                    ch = channels[r.channel_id]
                    if ch.message_encoding != "json":
                        # The ROS 2 channels (CDR): scripts/ros2_bag_check.py reads those.
                        ros2[ch.topic] = ros2.get(ch.topic, 0) + 1
                        if ch.topic in cdr:
                            cdr[ch.topic].append(bytes(r.data))
                        continue
                    messages.append(
                        (ch.topic, r.log_time, r.publish_time, json.loads(r.data))
                    )
                elif isinstance(r, Metadata):
                    metadata[r.name] = dict(r.metadata)
                elif isinstance(r, Attachment):
                    attachments.append(r.name)
        except EndOfFile:
            complete = False
    # The JSON channels have no schema record (a ROS 2 reader would refuse a jsonschema one):
    # their JSON Schemas are the `json_schemas` metadata.
    in_meta = metadata.get("json_schemas", {})
    schema_of = {
        ch.topic: json.loads(
            schemas[ch.schema_id].data if ch.schema_id else in_meta[ch.topic]
        )
        for ch in channels.values()
        if ch.message_encoding == "json"
    }
    return messages, metadata, attachments, complete, schema_of, ros2, cdr


def lookup(msg, path):
    cur = msg
    for part in path.split("."):
        name, _, idx = part.partition("[")
        cur = cur[name]
        if idx:
            cur = cur[int(idx[:-1])]
    return cur


def to_table(messages, metadata):
    """The CSV's columns, one row per /state message: a tick's other messages follow its state."""
    order = metadata["csv_column_order"]["order"].split(",")
    sources = {c: metadata["csv_columns"][c].split(" ", 1) for c in order}
    table = {c: [] for c in order}

    def flush(tick):
        if "/state" not in tick:
            return
        for c in order:
            topic, path = sources[c]
            msg = tick.get(topic)
            if path == "present":
                table[c].append(1 if msg is not None else 0)
            else:
                table[c].append(lookup(msg, path) if msg is not None else 0)

    tick = {}
    for topic, _, _, msg in messages:
        if topic not in TICK_TOPICS:
            continue
        if topic == "/state":
            flush(tick)
            tick = {}
        tick[topic] = msg
    flush(tick)
    return table


def to_table_v3(cdr):
    """An n-joint bag's table: one row per /joint_states message, the tick's command beside it
    (the k-th of each topic is tick k: the bag holds both for every tick, in order)."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    states = [store.deserialize_cdr(d, ROBOT_TOPICS["/joint_states"]) for d in cdr["/joint_states"]]
    commands = [
        store.deserialize_cdr(d, ROBOT_TOPICS["/effort_command"]) for d in cdr["/effort_command"]
    ]
    n = len(states[0].name) if states else 0
    table = {"tick": [], "t": []}
    for prefix in ("q", "qd", "effort_prev", "tau"):
        for j in range(1, n + 1):
            table[f"{prefix}{j}"] = []
    for k, (js, ec) in enumerate(zip(states, commands)):
        table["tick"].append(k)
        table["t"].append(js.header.stamp.sec + js.header.stamp.nanosec * 1e-9)
        for prefix, values in (
            ("q", js.position),
            ("qd", js.velocity),
            ("effort_prev", js.effort),
            ("tau", ec.data),
        ):
            for j in range(n):
                table[f"{prefix}{j + 1}"].append(float(values[j]))
    return table


def check_schemas(messages, schema_of):
    """Every message has exactly its schema's fields with its types. Returns the problems."""
    problems = []
    kinds = {
        "integer": lambda v: isinstance(v, int),
        "number": lambda v: isinstance(v, float),
        "string": lambda v: isinstance(v, str),
        "array": lambda v: isinstance(v, list) and all(isinstance(x, float) for x in v),
        "object": lambda v: isinstance(v, dict),
    }
    for topic, _, _, msg in messages:
        props = schema_of[topic]["properties"]
        if set(msg) != set(props):
            problems.append(f"{topic}: fields {sorted(msg)} vs schema {sorted(props)}")
        for k, p in props.items():
            if k in msg and not kinds[p["type"]](msg[k]):
                problems.append(f"{topic}.{k}: {msg[k]!r} is not {p['type']}")
        if len(problems) > 10:
            break
    return problems


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], [r for r in rows[1:] if len(r) == len(rows[0])]
    return {c: [float(r[i]) for r in body] for i, c in enumerate(header)}


def compare(table, csv_table, prefix, columns=None):
    """Exact equality, column by column (`columns`: only these, each in both). With `prefix`,
    the MCAP may hold fewer ticks than the CSV (a killed writer): its ticks must be the CSV's
    first ones."""
    n = len(table["tick"])
    m = len(csv_table["tick"])
    if columns is not None:
        missing = [c for c in columns if c not in table or c not in csv_table]
        if missing:
            return [f"columns missing: {missing}"]
        csv_table = {c: csv_table[c] for c in columns}
    elif set(table) != set(csv_table):
        return [f"columns differ: {sorted(set(table) ^ set(csv_table))}"]
    if n != m and not (prefix and n <= m):
        return [f"{n} ticks in the MCAP, {m} in the CSV"]
    bad = []
    for c in csv_table:
        for i in range(n):
            a, b = float(table[c][i]), csv_table[c][i]
            if a != b and not (math.isnan(a) and math.isnan(b)):
                bad.append(f"{c} row {i}: mcap {a!r} csv {b!r}")
                break
    return bad


def table_to_pandas(table):
    """A pandas DataFrame of the table, if pandas is installed (None otherwise)."""
    try:
        import pandas
    except ImportError:
        return None
    return pandas.DataFrame(table)


COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")


def svg_plot(table, path):
    """q1, q2 and their references against t (an n-joint bag: every joint's angle, which is all
    it has), as an SVG polyline plot."""
    t = table["t"]
    if "q1_ref" in table:
        series = [
            ("q1", COLORS[0], None),
            ("q1_ref", COLORS[0], "4 3"),
            ("q2", COLORS[1], None),
            ("q2_ref", COLORS[1], "4 3"),
        ]
        title = "joint angles and references (rad) vs t (s)"
    else:
        joints = sum(1 for c in table if c[:1] == "q" and c[1:].isdigit())
        series = [(f"q{j}", COLORS[(j - 1) % len(COLORS)], None) for j in range(1, joints + 1)]
        title = "joint positions (rad or m) vs t (s)"
    # A reference is 0 on ticks whose torque never arrived; plot only ticks that have it.
    present = table.get("torque_present")
    keep = [i for i, p in enumerate(present or []) if p == 1] or list(range(len(t)))
    w, h, pad = 800, 400, 50
    t0, t1 = min(t), max(t) if max(t) > min(t) else min(t) + 1
    ys = [table[s][i] for s, _, _ in series for i in keep]
    y0, y1 = min(ys), max(ys) if max(ys) > min(ys) else min(ys) + 1

    def xy(i, s):
        x = pad + (t[i] - t0) / (t1 - t0) * (w - 2 * pad)
        y = h - pad - (table[s][i] - y0) / (y1 - y0) * (h - 2 * pad)
        return f"{x:.1f},{y:.1f}"

    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}">',
        f'<rect width="{w}" height="{h}" fill="white"/>',
        f'<text x="{w / 2}" y="20" text-anchor="middle">{title}</text>',
        f'<text x="{pad}" y="{h - 15}">{t0:.2f} s</text>',
        f'<text x="{w - pad}" y="{h - 15}" text-anchor="end">{t1:.2f} s</text>',
        f'<text x="5" y="{pad}">{y1:.3f}</text><text x="5" y="{h - pad}">{y0:.3f}</text>',
    ]
    step = max(1, len(keep) // 2000)
    for k, (s, color, dash) in enumerate(series):
        pts = " ".join(xy(i, s) for i in keep[::step])
        d = f' stroke-dasharray="{dash}"' if dash else ""
        out.append(f'<polyline fill="none" stroke="{color}"{d} points="{pts}"/>')
        out.append(f'<text x="{w - 120}" y="{40 + 15 * k}" fill="{color}">{s}</text>')
    out.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(out) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mcap")
    ap.add_argument("--svg", help="write the joints-vs-references figure here")
    ap.add_argument("--compare", metavar="CSV", help="check the table equals this recording.csv")
    ap.add_argument(
        "--prefix",
        action="store_true",
        help="with --compare: the MCAP may hold only the CSV's first ticks (a killed run)",
    )
    a = ap.parse_args()
    messages, metadata, attachments, complete, schema_of, ros2, cdr = read_mcap(a.mcap)
    robot_bag = "csv_columns" not in metadata and bool(cdr["/joint_states"])
    if robot_bag:
        table = to_table_v3(cdr)
    elif "csv_columns" in metadata:
        table = to_table(messages, metadata)
    else:
        sys.exit(
            f"{a.mcap}: neither a stack recording (no csv_columns metadata) nor an n-joint bag "
            "(no /joint_states)"
        )
    topics = {}
    for topic, *_ in messages:
        topics[topic] = topics.get(topic, 0) + 1
    topics.update(ros2)
    ticks = table["tick"]
    print(
        json.dumps(
            {
                "complete": complete,
                "ticks": len(ticks),
                "first_tick": ticks[0] if ticks else None,
                "last_tick": ticks[-1] if ticks else None,
                "consecutive": all(b == a + 1 for a, b in zip(ticks, ticks[1:])),
                "columns": len(table),
                "topics": topics,
                "attachments": attachments,
                "events": [
                    (m["tick"], m["kind"]) for tp, _, _, m in messages if tp == "/events"
                ][:20],
            }
        )
    )
    problems = check_schemas(messages, schema_of)
    if a.compare:
        # The bag's t is its header stamp (ns): not the CSV's k·dt to the bit, so not compared.
        columns = [c for c in table if c != "t"] if robot_bag else None
        problems += compare(table, read_csv(a.compare), a.prefix, columns)
    if a.svg:
        svg_plot(table, a.svg)
        print(f"figure: {a.svg}")
    df = table_to_pandas(table)
    if df is not None:
        print(f"pandas: {df.shape[0]} rows x {df.shape[1]} columns")
    for p in problems:
        print(f"MISMATCH {p}")
    if problems:
        sys.exit(1)
    if a.compare:
        compared = len(columns) if columns is not None else len(table)
        print(f"identical: {compared} columns x {len(ticks)} ticks equal {a.compare}")


if __name__ == "__main__":
    main()
