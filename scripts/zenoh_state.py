#!/usr/bin/env python3
"""Subscribe to a robot's state key over Zenoh and print the samples, decoded from the byte
layout documented in docs/INTERFACES.md alone (no binding of the stack's types).

Two contracts: `--contract v2` (the default; the paper's two-joint stack, `supervisor run
--bridge`, ftc.StateSample.v2 of 200 bytes) and `--contract v3` (an n-joint arm, `supervisor
robot run --bridge`, ftc.StateSample.v3 of 424 bytes: n joints, up to 8). With v3 the client
first asks the bridge's info key for the arm's joint names and rate and prints them, then
checks every sample's joint count and rate against them.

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

# docs/INTERFACES.md: little-endian, no padding; the same 24-byte header in both contracts.
HEADER = struct.Struct("<IIQQ")  # layout_version @0, instance @4, tick @8, stamp_ns @16

# ftc.StateSample.v2, 200 bytes.
V2_SIZE = 200
V2_T, V2_Q, V2_ALPHA, V2_MISSES = 40, 48, 112, 136

# ftc.StateSample.v3, 424 bytes: joint arrays of 8 doubles, entries from `joints` on zero.
V3_SIZE = 424
V3_MAX_JOINTS = 8
V3_T, V3_RATE, V3_JOINTS, V3_Q, V3_ALPHA, V3_MISSES, V3_SAFETY = 40, 48, 56, 64, 320, 392, 400


def decode_state(b: bytes) -> dict:
    """ftc.StateSample.v2."""
    if len(b) != V2_SIZE:
        raise ValueError(f"payload of {len(b)} bytes, a v2 StateSample has {V2_SIZE}")
    version, instance, tick, stamp_ns = HEADER.unpack_from(b, 0)
    (t,) = struct.unpack_from("<d", b, V2_T)
    q = struct.unpack_from("<2d", b, V2_Q)
    alpha = struct.unpack_from("<2d", b, V2_ALPHA)
    (misses,) = struct.unpack_from("<Q", b, V2_MISSES)
    return {"version": version, "tick": tick, "stamp_ns": stamp_ns, "t": t, "q": q,
            "alpha": alpha, "misses": misses}


def decode_state_v3(b: bytes) -> dict:
    """ftc.StateSample.v3: the joint arrays cut to the sample's n joints."""
    if len(b) != V3_SIZE:
        raise ValueError(f"payload of {len(b)} bytes, a v3 StateSample has {V3_SIZE}")
    version, instance, tick, stamp_ns = HEADER.unpack_from(b, 0)
    t, rate_hz = struct.unpack_from("<2d", b, V3_T)
    (n,) = struct.unpack_from("<Q", b, V3_JOINTS)
    if not 1 <= n <= V3_MAX_JOINTS:
        raise ValueError(f"a v3 StateSample with {n} joints (1 to {V3_MAX_JOINTS})")
    q = struct.unpack_from(f"<{n}d", b, V3_Q)
    alpha = struct.unpack_from(f"<{n}d", b, V3_ALPHA)
    misses, safety = struct.unpack_from("<QQ", b, V3_MISSES)
    return {"version": version, "tick": tick, "stamp_ns": stamp_ns, "t": t, "rate_hz": rate_hz,
            "joints": n, "q": q, "alpha": alpha, "misses": misses, "safety": safety}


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


def query_info(session, key: str, deadline: float):
    """The v3 bridge's description of the arm (JSON on ftc/<robot>/<NS>/info), asked again
    until it answers or the deadline passes (the bridge may not be up yet)."""
    while time.monotonic() < deadline:
        for reply in session.get(key, timeout=min(2.0, max(0.1, deadline - time.monotonic()))):
            if reply.ok is not None:
                return json.loads(bytes(reply.ok.payload.to_bytes()))
        time.sleep(0.2)
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", default="tcp/127.0.0.1:7447", help="zenoh endpoint")
    ap.add_argument("--robot", required=True)
    ap.add_argument("--namespace", default=None,
                    help="the stack's namespace (default: ftc for v2, ftc-robot for v3)")
    ap.add_argument("--contract", choices=["v2", "v3"], default="v2",
                    help="v2: supervisor run (two joints); v3: supervisor robot run (n joints)")
    ap.add_argument("--count", type=int, default=20, help="samples to print, then exit")
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for samples")
    args = ap.parse_args()
    v3 = args.contract == "v3"
    ns = args.namespace or ("ftc-robot" if v3 else "ftc")

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    key = f"ftc/{args.robot}/{ns}/state"
    samples: "queue.Queue[bytes]" = queue.Queue()
    deadline = time.monotonic() + args.timeout
    session = open_session(conf, deadline)
    if session is None:
        print(f"no Zenoh router or bridge answered on {args.connect} within {args.timeout} s",
              file=sys.stderr)
        return 4
    with session:
        info = None
        if v3:
            info_key = f"ftc/{args.robot}/{ns}/info"
            info = query_info(session, info_key, deadline)
            if info is None:
                print(f"no answer on {info_key} within {args.timeout} s (is the bridge "
                      f"running with --contract v3?)", file=sys.stderr)
                return 4
            if info.get("contract") != "v3":
                print(f"{info_key} describes contract {info.get('contract')}, not v3",
                      file=sys.stderr)
                return 3
            print(f"info contract v3 rate {info['rate_hz']!r} joints {','.join(info['joints'])}",
                  flush=True)
        sub = session.declare_subscriber(key, lambda s: samples.put(bytes(s.payload.to_bytes())))
        printed = 0
        while printed < args.count:
            left = deadline - time.monotonic()
            if left <= 0:
                print(f"only {printed} samples on {key} within {args.timeout} s", file=sys.stderr)
                return 2
            try:
                payload = samples.get(timeout=left)
            except queue.Empty:
                continue
            try:
                s = decode_state_v3(payload) if v3 else decode_state(payload)
            except ValueError as e:
                print(f"{key}: {e}", file=sys.stderr)
                return 3
            want = 3 if v3 else 2
            if s["version"] != want:
                print(f"sample of layout version {s['version']}, expected {want}",
                      file=sys.stderr)
                return 3
            if v3:
                if s["joints"] != len(info["joints"]) or s["rate_hz"] != info["rate_hz"]:
                    print(f"a sample of {s['joints']} joints at {s['rate_hz']} Hz, the bridge "
                          f"said {len(info['joints'])} at {info['rate_hz']}", file=sys.stderr)
                    return 3
                # Every float as repr: the shortest text that reads back as the same double.
                print(f"tick {s['tick']} t {s['t']!r} joints {s['joints']} misses {s['misses']} "
                      f"safety {s['safety']} q {','.join(repr(x) for x in s['q'])} "
                      f"alpha {','.join(repr(x) for x in s['alpha'])}", flush=True)
            else:
                print(f"tick {s['tick']:6d}  t {s['t']:7.2f} s  q1 {s['q'][0]:+.5f}  "
                      f"q2 {s['q'][1]:+.5f} rad  alpha {s['alpha'][0]:.2f},{s['alpha'][1]:.2f}",
                      flush=True)
            printed += 1
        sub.undeclare()
    return 0


if __name__ == "__main__":
    sys.exit(main())
