#!/usr/bin/env python3
"""Subscribe to a robot's state key over Zenoh and print the samples, decoded from the byte
layout documented in docs/INTERFACES.md alone (no binding of the stack's types).

Needs the eclipse-zenoh package (pip install eclipse-zenoh==1.10.2). Multicast scouting is off:
the client connects to the endpoint given, by default the bridge's tcp/127.0.0.1:7447.
"""
import argparse
import json
import queue
import struct
import sys
import time

import zenoh

LAYOUT_VERSION = 2
STATE_SIZE = 200
# docs/INTERFACES.md, ftc.StateSample.v2: little-endian, no padding.
HEADER = struct.Struct("<IIQQ")  # layout_version @0, instance @4, tick @8, stamp_ns @16
T_OFFSET, Q_OFFSET, ALPHA_OFFSET, MISSES_OFFSET = 40, 48, 112, 136


def decode_state(b: bytes) -> dict:
    if len(b) != STATE_SIZE:
        raise ValueError(f"payload of {len(b)} bytes, a StateSample has {STATE_SIZE}")
    version, instance, tick, stamp_ns = HEADER.unpack_from(b, 0)
    (t,) = struct.unpack_from("<d", b, T_OFFSET)
    q = struct.unpack_from("<2d", b, Q_OFFSET)
    alpha = struct.unpack_from("<2d", b, ALPHA_OFFSET)
    (misses,) = struct.unpack_from("<Q", b, MISSES_OFFSET)
    return {"version": version, "tick": tick, "stamp_ns": stamp_ns, "t": t, "q": q,
            "alpha": alpha, "misses": misses}


def open_session(conf: "zenoh.Config", deadline: float):
    """A client's open fails at once when nothing listens yet; the client may well be started
    before the robot (or its bridge), so keep trying until the deadline."""
    while True:
        try:
            return zenoh.open(conf)
        except zenoh.ZError:
            if time.monotonic() + 0.2 >= deadline:
                return None
            time.sleep(0.2)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", default="tcp/127.0.0.1:7447", help="zenoh endpoint")
    ap.add_argument("--robot", required=True)
    ap.add_argument("--namespace", default="ftc")
    ap.add_argument("--count", type=int, default=20, help="samples to print, then exit")
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for samples")
    args = ap.parse_args()

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    key = f"ftc/{args.robot}/{args.namespace}/state"
    samples: "queue.Queue[bytes]" = queue.Queue()
    deadline = time.monotonic() + args.timeout
    session = open_session(conf, deadline)
    if session is None:
        print(f"no Zenoh router or bridge answered on {args.connect} within {args.timeout} s",
              file=sys.stderr)
        return 4
    with session:
        sub = session.declare_subscriber(key, lambda s: samples.put(bytes(s.payload.to_bytes())))
        printed = 0
        while printed < args.count:
            left = deadline - time.monotonic()
            if left <= 0:
                print(f"only {printed} samples on {key} within {args.timeout} s", file=sys.stderr)
                return 2
            try:
                s = decode_state(samples.get(timeout=left))
            except queue.Empty:
                continue
            if s["version"] != LAYOUT_VERSION:
                print(f"sample of layout version {s['version']}, expected {LAYOUT_VERSION}",
                      file=sys.stderr)
                return 3
            print(f"tick {s['tick']:6d}  t {s['t']:7.2f} s  q1 {s['q'][0]:+.5f}  "
                  f"q2 {s['q'][1]:+.5f} rad  alpha {s['alpha'][0]:.2f},{s['alpha'][1]:.2f}",
                  flush=True)
            printed += 1
        sub.undeclare()
    return 0


if __name__ == "__main__":
    sys.exit(main())
