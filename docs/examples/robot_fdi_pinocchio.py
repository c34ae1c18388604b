#!/usr/bin/env python3
"""Your own n-joint fdi process, in Python: a generalized-momentum observer on Pinocchio's
rigid-body dynamics of the arm's URDF, speaking wire contract v3 (docs/FDI-CONTRACT.md,
"n joints") through the official iceoryx2 binding. Nothing in it comes from this project's
Rust code: the dynamics are Pinocchio's, the thresholds its own.

    pip install iceoryx2==0.10.0 pin==4.1.0
    supervisor robot replay BAG.mcap --robot panda \\
        --fdi-command "python3 docs/examples/robot_fdi_pinocchio.py --urdf robots/panda.urdf"

(`supervisor robot replay` appends `--namespace NS --clock lockstep`.)

Per state k (position q, velocity q̇ and the command τ of k − 1 in the sample): the momentum
p = M(q)q̇ and its observer r = K_O (p − p₀ − ∫(τ − β + r) dt), β = g(q) − C(q, q̇)ᵀq̇ + D q̇,
so that r follows the torque the drives did not deliver, with the sign of a loss: r ≈ −α·τ.
The band of each joint is learned over the first --calibrate-s seconds (the log must start
healthy): --margin times the largest |r| seen, plus --floor. An alarm needs --confirm ticks
above the band; the joint isolated is the one furthest above its band; α̂ is the least-squares
fit of −r against τ on that joint since the alarm.
"""
import argparse
import ctypes
import sys
import time

import iceoryx2 as iox2
import numpy as np
import pinocchio as pin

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
    """ftc.StateSample.v3, 424 bytes (docs/INTERFACES.md)."""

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


class FdiSampleV3(ctypes.Structure):
    """ftc.FdiSample.v3, 272 bytes (docs/INTERFACES.md)."""

    _fields_ = [
        ("header", Header),
        ("state_stamp_ns", ctypes.c_uint64),
        ("joints", ctypes.c_uint64),
        ("r", J),
        ("alpha_hat", J),
        ("alpha_fit", J),
        ("payload_kg", ctypes.c_double),
        ("alarm", ctypes.c_uint32),
        ("isolated_joint", ctypes.c_uint32),
        ("alarm_s", ctypes.c_double),
        ("payload_change_s", ctypes.c_double),
        ("compute_ns", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "ftc.FdiSample.v3"


class Observer:
    def __init__(self, urdf: str, n: int, k_o: float):
        full = pin.buildModelFromUrdf(urdf)
        # The stack drives the chain's first n movable joints; the rest (gripper fingers) are
        # held at zero, as the stack's plant holds them.
        lock = [i for i in range(1 + n, full.njoints)]
        self.model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
        if self.model.nv != n:
            raise SystemExit(f"{urdf}: {self.model.nv} joints after locking, the state has {n}")
        self.data = self.model.createData()
        self.n, self.k_o = n, k_o
        self.damping = np.array(self.model.damping)
        self.integral = np.zeros(n)
        self.p0 = None
        self.beta = np.zeros(n)
        self.r = np.zeros(n)

    def step(self, q, qd, tau_prev, dt):
        m, d = self.model, self.data
        pin.crba(m, d, q)  # fills the upper triangle of d.M
        M = np.triu(d.M) + np.triu(d.M, 1).T
        p = M @ qd
        if self.p0 is None:
            self.p0 = p
        else:
            self.integral += dt * (tau_prev - self.beta + self.r)
        self.r = self.k_o * (p - self.p0 - self.integral)
        C = pin.computeCoriolisMatrix(m, d, q, qd)
        g = pin.computeGeneralizedGravity(m, d, q)
        self.beta = g - C.T @ qd + self.damping * qd
        return self.r


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--urdf", required=True)
    ap.add_argument("--k-o", type=float, default=25.0, help="observer gain (1/s)")
    ap.add_argument("--calibrate-s", type=float, default=2.0)
    ap.add_argument("--skip-s", type=float, default=0.5, help="start transient left out of the band")
    ap.add_argument("--margin", type=float, default=2.0)
    ap.add_argument("--floor", type=float, default=0.5, help="N·m added to every band")
    ap.add_argument("--confirm", type=int, default=10, help="ticks above the band for an alarm")
    # What the stack appends.
    ap.add_argument("--namespace", required=True)
    ap.add_argument("--clock", default="realtime")
    ap.add_argument("--instance", type=int, default=1)
    a = ap.parse_args()
    assert ctypes.sizeof(StateSampleV3) == 424 and ctypes.sizeof(FdiSampleV3) == 272

    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
    svc = lambda s: iox2.ServiceName.new(f"{a.namespace}/{s}")
    deadline = time.monotonic() + 30
    while True:
        try:
            state = node.service_builder(svc("state")).publish_subscribe(StateSampleV3).open()
            fdi = node.service_builder(svc("fdi")).publish_subscribe(FdiSampleV3).open()
            break
        except Exception as e:  # the supervisor creates the services
            if time.monotonic() > deadline:
                print(f"no v3 services under '{a.namespace}': {e}", file=sys.stderr)
                return 2
            time.sleep(0.05)
    inbox = node.service_builder(svc("wake/fdi")).event().open_or_create().listener_builder().create()
    wake_sup = node.service_builder(svc("wake/supervisor")).event().open_or_create().notifier_builder().create()
    sub = state.subscriber_builder().create()
    pub = fdi.publisher_builder().create()

    obs = None
    band = above = None
    alarm_s, iso, st, tt, rr, ticks = -1.0, 0, 0.0, 0.0, 0.0, 0
    while True:
        try:
            inbox.timed_wait(iox2.Duration.from_millis(200))  # drains every pending event
        except Exception as e:
            print(f"robot_fdi_pinocchio: the wait failed: {e!r}", file=sys.stderr)
            break
        while True:
            sample = sub.receive()
            if sample is None:
                break
            s = sample.payload().contents
            t0 = time.monotonic_ns()
            n = s.joints
            if obs is None:
                obs = Observer(a.urdf, n, a.k_o)
                band, above = np.zeros(n), np.zeros(n, dtype=int)
            q = np.array(s.q[:n])
            qd = np.array(s.qd[:n])
            tau = np.array(s.tau_cmd_prev[:n])
            r = obs.step(q, qd, tau, 1.0 / s.rate_hz)
            out = FdiSampleV3()
            out.header.layout_version, out.header.instance, out.header.tick = 3, a.instance, s.header.tick
            out.state_stamp_ns, out.joints, out.alarm_s, out.payload_change_s = s.header.stamp_ns, n, -1.0, -1.0
            if a.skip_s <= s.t < a.calibrate_s:
                band = np.maximum(band, np.abs(r))
            elif s.t >= a.calibrate_s:
                limit = a.margin * band + a.floor
                above = np.where(np.abs(r) > limit, above + 1, 0)
                if alarm_s < 0 and above.max() >= a.confirm:
                    alarm_s = s.t
                    iso = int(np.argmax(np.abs(r) / limit)) + 1
                if iso:
                    j = iso - 1
                    st += -r[j] * tau[j]
                    tt += tau[j] * tau[j]
                    rr += r[j] * r[j]
                    if tt > 0 and rr > 0:
                        alpha = min(max(st / tt, 0.0), 0.99)
                        out.alpha_hat[j] = alpha
                        # R² of r ≈ −α·τ: how much of the residual the loss explains.
                        res = rr - 2 * alpha * st + alpha * alpha * tt
                        out.alpha_fit[j] = min(max(1 - res / rr, 0.0), 1.0)
            for j in range(n):
                out.r[j] = r[j]
            if alarm_s >= 0:
                out.alarm, out.isolated_joint, out.alarm_s = 1, iso, alarm_s
            out.compute_ns = time.monotonic_ns() - t0
            out.header.stamp_ns = time.monotonic_ns()
            sample_out = pub.loan_uninit()
            sample_out = sample_out.write_payload(out)
            sample_out.send()
            wake_sup.notify()
            ticks += 1
    print(f"robot_fdi_pinocchio: {ticks} ticks", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
