#!/usr/bin/env python3
"""Training, checking and test CSVs for `fdi anfis fit` from another two-link simulator.

    anfis_twolink_data.py --out DIR [--seed 2025] [--train-runs 8] [--check-runs 4]
                          [--test-runs 4] [--seconds 5.5]

The arm is not the paper's (point masses of 1 kg at the ends of 1 m links, no friction): a
MuJoCo model of two capsule links in a vertical plane, 0.55 m / 2.4 kg and 0.42 m / 1.1 kg with
distributed mass, joint damping 0.30 / 0.15 N·m·s, dry friction (frictionloss) 0.35 / 0.20 N·m
and motor armature 0.025 / 0.012 kg·m², integrated by MuJoCo's RK4 at 1 kHz.

Each run tracks a random multi-sine reference (three sines per joint, amplitudes, frequencies
and phases drawn per run) with a PD law plus a rough gravity feed-forward (the controller's
own idea of the arm, 20 % off), updated at 100 Hz and held between updates, plus a
zero-mean torque dither. Runs of the three files use disjoint seeds.

Columns of every file, one row per 10 ms tick t (from 0.5 s into the run):
  tau1, tau2      torque applied over [t, t + dt] (N·m)
  q1, q2          joint angles at t (rad)
  qd1, qd2        joint velocities at t (rad/s)
  eq1, eq2        q(t + dt) − q(t) − dt·q̇(t): the next angle over the Euler predictor (rad)
  eqd1, eqd2      q̇(t + dt) − q̇(t) (rad/s)

The defaults give 8 × 500 = 4 000 training rows and 2 000 rows each of checking and test data.
Deterministic for a seed (MuJoCo's RK4 has no randomness). Needs numpy and mujoco.
"""
import argparse
import os
import sys

import numpy as np

DT = 0.01
SUBSTEPS = 10
WARMUP_S = 0.5

MJCF = """
<mujoco model="two-link-other">
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="link1" pos="0 0 0">
      <joint name="j1" type="hinge" axis="0 1 0" damping="0.30" frictionloss="0.35"
             armature="0.025"/>
      <geom type="capsule" fromto="0 0 0 0.55 0 0" size="0.035" mass="2.4"/>
      <body name="link2" pos="0.55 0 0">
        <joint name="j2" type="hinge" axis="0 1 0" damping="0.15" frictionloss="0.20"
               armature="0.012"/>
        <geom type="capsule" fromto="0 0 0 0.42 0 0" size="0.025" mass="1.1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

COLUMNS = ["tau1", "tau2", "q1", "q2", "qd1", "qd2", "eq1", "eq2", "eqd1", "eqd2"]


def gravity_guess(q):
    """The controller's gravity feed-forward: point masses, 20 % off the arm's own."""
    g = 9.81 * 0.8
    m1, m2, l1, l2 = 2.4, 1.1, 0.55, 0.42
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    return np.array(
        [g * ((m1 / 2 + m2) * l1 * c1 + m2 * l2 / 2 * c12), g * m2 * l2 / 2 * c12]
    )


def run(model, data, rng, seconds):
    import mujoco

    amp = rng.uniform(0.15, 0.6, size=(2, 3))
    freq = rng.uniform(0.1, 0.9, size=(2, 3))
    phase = rng.uniform(0.0, 2 * np.pi, size=(2, 3))
    offset = np.array([rng.uniform(-0.6, 0.6), rng.uniform(-0.8, 0.8)])
    kp, kd = np.array([60.0, 30.0]), np.array([9.0, 4.5])

    def reference(t):
        w = 2 * np.pi * freq
        q = offset + (amp * np.sin(w * t + phase)).sum(axis=1)
        qd = (amp * w * np.cos(w * t + phase)).sum(axis=1)
        return q, qd

    mujoco.mj_resetData(model, data)
    data.qpos[:] = reference(0.0)[0]
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    rows = []
    ticks = int(round(seconds / DT))
    for k in range(ticks):
        t = k * DT
        q, qd = data.qpos.copy(), data.qvel.copy()
        qr, qdr = reference(t)
        tau = kp * (qr - q) + kd * (qdr - qd) + gravity_guess(q)
        tau += rng.normal(0.0, [0.4, 0.2])
        data.ctrl[:] = 0.0
        data.qfrc_applied[:] = tau
        for _ in range(SUBSTEPS):
            mujoco.mj_step(model, data)
        q1, qd1 = data.qpos.copy(), data.qvel.copy()
        if not (np.all(np.isfinite(q1)) and np.all(np.isfinite(qd1))):
            raise RuntimeError(f"the simulation diverged at t = {t:.2f} s")
        if t >= WARMUP_S:
            eq = q1 - q - DT * qd
            eqd = qd1 - qd
            rows.append([*tau, *q, *qd, *eq, *eqd])
    return rows


def write(path, rows):
    with open(path, "w") as f:
        f.write(",".join(COLUMNS) + "\n")
        for r in rows:
            f.write(",".join(repr(float(v)) for v in r) + "\n")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    p.add_argument("--seed", type=int, default=2025)
    p.add_argument("--train-runs", type=int, default=8)
    p.add_argument("--check-runs", type=int, default=4)
    p.add_argument("--test-runs", type=int, default=4)
    p.add_argument("--seconds", type=float, default=5.5)
    a = p.parse_args()
    if min(a.train_runs, a.check_runs, a.test_runs) < 1 or not a.seconds > WARMUP_S + DT:
        sys.exit("error: every split needs at least one run and --seconds must exceed 0.51")
    try:
        import mujoco
    except ImportError:
        sys.exit("error: this script needs the mujoco package (pip install mujoco numpy)")
    model = mujoco.MjModel.from_xml_string(MJCF)
    data = mujoco.MjData(model)
    os.makedirs(a.out, exist_ok=True)
    # One seed sequence per split, spawned from --seed: no run of one split shares a stream
    # with another's.
    seqs = np.random.SeedSequence(a.seed).spawn(3)
    for (name, runs), seq in zip(
        [("train", a.train_runs), ("check", a.check_runs), ("test", a.test_runs)], seqs
    ):
        rng = np.random.default_rng(seq)
        rows = [r for _ in range(runs) for r in run(model, data, rng, a.seconds)]
        path = os.path.join(a.out, f"{name}.csv")
        write(path, rows)
        print(f"wrote {len(rows)} rows to {path}")


if __name__ == "__main__":
    main()
