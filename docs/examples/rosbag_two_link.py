#!/usr/bin/env python3
"""Write a ROS 2 bag (MCAP) of a two-link arm simulated here, not by this project's stack:
the worked example of `supervisor replay` on another robot's log (docs/INTERFACES.md, "Replay").

    pip install rosbags==0.11.9 numpy
    python3 docs/examples/rosbag_two_link.py --out /tmp/arm_bag
    target/release/supervisor replay /tmp/arm_bag/arm_bag.mcap --joints shoulder,elbow \\
        --joint-states /arm/joint_states --effort-command /arm/effort_controller/commands \\
        --fdi cusum

The arm: two 1 kg point masses at the ends of two 1 m links (the textbook planar arm), RK4 at
1 kHz, a PD controller with gravity compensation (not the stack's computed-torque PID) tracking
q1 = 0.5 sin(0.8 t), q2 = -0.4 cos(0.6 t), and a 40 % loss of the elbow's torque from t = 10 s.
The bag has what a ros2_control arm records: sensor_msgs/msg/JointState on /arm/joint_states
(joints shoulder, elbow and a gripper the diagnosis ignores) and the effort controller's
std_msgs/msg/Float64MultiArray on /arm/effort_controller/commands (shoulder, elbow), at
--rate Hz (100 by default; another rate is what `supervisor replay` refuses).
"""

import argparse
import math
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

G = 9.81


def dynamics(q, qd, tau):
    """q̈ of the planar two-link arm with point masses m1 = m2 = 1 kg, links a1 = a2 = 1 m."""
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    m11, m12, m22 = 3.0 + 2.0 * c2, 1.0 + c2, 1.0
    h = s2
    v = np.array([-h * (2 * qd[0] * qd[1] + qd[1] ** 2), h * qd[0] ** 2])
    c12 = math.cos(q[0] + q[1])
    g = np.array([2 * G * math.cos(q[0]) + G * c12, G * c12])
    m = np.array([[m11, m12], [m12, m22]])
    return np.linalg.solve(m, tau - v - g)


def gravity(q):
    c12 = math.cos(q[0] + q[1])
    return np.array([2 * G * math.cos(q[0]) + G * c12, G * c12])


def reference(t):
    return (
        np.array([0.5 * math.sin(0.8 * t), -0.4 * math.cos(0.6 * t)]),
        np.array([0.4 * math.cos(0.8 * t), 0.24 * math.sin(0.6 * t)]),
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="bag directory to create")
    ap.add_argument("--rate", type=float, default=100.0, help="messages per second")
    ap.add_argument("--duration", type=float, default=20.0, help="s")
    ap.add_argument("--fault-at", type=float, default=10.0, help="s; negative: no fault")
    ap.add_argument("--alpha", type=float, default=0.4, help="elbow torque lost")
    ap.add_argument("--names", default="shoulder,elbow,gripper")
    a = ap.parse_args()
    ts = get_typestore(Stores.ROS2_HUMBLE)
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    Array = ts.types["std_msgs/msg/Float64MultiArray"]
    Layout = ts.types["std_msgs/msg/MultiArrayLayout"]
    Dim = ts.types["std_msgs/msg/MultiArrayDimension"]
    names = a.names.split(",")
    dt = 1.0 / a.rate
    sub = max(1, round(dt / 1e-3))
    h = dt / sub
    kp, kv = np.array([100.0, 100.0]), np.array([20.0, 20.0])
    q, qd = np.array([0.0, -0.4]), np.array([0.4, 0.0])
    t0_ns = 1_700_000_000 * 10**9
    with Writer(Path(a.out), version=8, storage_plugin=StoragePlugin.MCAP) as w:
        cj = w.add_connection("/arm/joint_states", JointState.__msgtype__, typestore=ts)
        cc = w.add_connection("/arm/effort_controller/commands", Array.__msgtype__, typestore=ts)
        for k in range(round(a.duration * a.rate)):
            t = k * dt
            stamp = t0_ns + round(t * 1e9)
            qr, qdr = reference(t)
            tau = gravity(q) + kp * (qr - q) + kv * (qdr - qd)
            lost = np.array([0.0, a.alpha if 0 <= a.fault_at <= t else 0.0])
            applied = (1.0 - lost) * tau
            pad = [0.0] * (len(names) - 2)
            js = JointState(
                header=Header(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id=""),
                name=names,
                position=np.array([*q, *pad]),
                velocity=np.array([*qd, *pad]),
                effort=np.array([*applied, *pad]),
            )
            w.write(cj, stamp, ts.serialize_cdr(js, JointState.__msgtype__))
            cmd = Array(
                layout=Layout(dim=[Dim(label="joints", size=2, stride=2)], data_offset=0),
                data=np.array(tau),
            )
            w.write(cc, stamp + 200_000, ts.serialize_cdr(cmd, Array.__msgtype__))
            for _ in range(sub):  # RK4 with the torque held over the interval
                def f(x, v):
                    return v, dynamics(x, v, applied)

                k1 = f(q, qd)
                k2 = f(q + h / 2 * k1[0], qd + h / 2 * k1[1])
                k3 = f(q + h / 2 * k2[0], qd + h / 2 * k2[1])
                k4 = f(q + h * k3[0], qd + h * k3[1])
                q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
                qd = qd + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    print(f"bag: {Path(a.out) / (Path(a.out).name + '.mcap')}")


if __name__ == "__main__":
    main()
