#!/usr/bin/env python3
"""Subscribe to the state service of a running n-joint stack (`supervisor robot run`, wire
contract v3) and print samples.

Uses the official iceoryx2 Python binding (pip install iceoryx2==0.10.0) and a ctypes mirror of
`ftc.StateSample.v3` from docs/INTERFACES.md. Usage:

    scripts/robot_state_listener.py [--namespace ftc-robot] [--count 20]

Prints one line per state sample: tick, simulated time, the joint count, the rate, the safety
mode, and the measured positions of joints 1..n (rad or m), every float as Python's repr (the
shortest text that reads back as the same double).
"""

import argparse
import ctypes
import sys
import time

import iceoryx2 as iox2

LAYOUT_VERSION = 3
MAX_JOINTS = 8
J = ctypes.c_double * MAX_JOINTS


class Header(ctypes.Structure):
    _fields_ = [
        ("layout_version", ctypes.c_uint32),
        ("instance", ctypes.c_uint32),
        ("tick", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
    ]


class StateSampleV3(ctypes.Structure):
    """ftc.StateSample.v3: 424 bytes, see docs/INTERFACES.md."""

    _fields_ = [
        ("header", Header),
        ("deadline_ns", ctypes.c_uint64),
        ("wake_ns", ctypes.c_uint64),
        ("t", ctypes.c_double),
        ("rate_hz", ctypes.c_double),
        ("joints", ctypes.c_uint64),
        ("q", J),
        ("qd", J),
        ("tau_cmd_prev", J),
        ("tau_applied_prev", J),
        ("fault_alpha", J),
        ("torque_tick_prev", ctypes.c_uint64),
        ("deadline_misses", ctypes.c_uint64),
        ("safety_mode", ctypes.c_uint64),
        ("compute_ns", ctypes.c_uint64),
        ("rtt_prev_ns", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "ftc.StateSample.v3"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--namespace", default="ftc-robot")
    ap.add_argument("--count", type=int, default=20, help="samples to print, then exit")
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for samples")
    args = ap.parse_args()

    assert ctypes.sizeof(StateSampleV3) == 424, "layout drifted from docs/INTERFACES.md"
    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
    name = iox2.ServiceName.new(f"{args.namespace}/state")
    deadline = time.monotonic() + args.timeout
    service = None
    while service is None:
        try:
            service = node.service_builder(name).publish_subscribe(StateSampleV3).open()
        except Exception as e:  # the stack may not have created the service yet
            if time.monotonic() > deadline:
                print(f"no v3 state service '{args.namespace}/state': {e}", file=sys.stderr)
                return 2
            time.sleep(0.1)
    subscriber = service.subscriber_builder().create()

    printed = 0
    while printed < args.count:
        sample = subscriber.receive()
        if sample is None:
            if time.monotonic() > deadline:
                print(f"only {printed} samples within {args.timeout} s", file=sys.stderr)
                return 1
            node.wait(iox2.Duration.from_millis(1))
            continue
        s = sample.payload().contents
        if s.header.layout_version != LAYOUT_VERSION:
            print(f"sample of layout version {s.header.layout_version}, expected {LAYOUT_VERSION}",
                  file=sys.stderr)
            return 3
        n = s.joints
        if not 1 <= n <= MAX_JOINTS:
            print(f"sample with {n} joints", file=sys.stderr)
            return 3
        q = ",".join(repr(s.q[j]) for j in range(n))
        print(f"tick {s.header.tick} t {s.t!r} joints {n} rate {s.rate_hz!r} "
              f"safety {s.safety_mode} q {q}")
        printed += 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
