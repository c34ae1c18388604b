#!/usr/bin/env python3
"""Rigid-body dynamics of a URDF chain by Pinocchio and MuJoCo, on states given in a CSV.

    dynamics_oracle.py --urdf FILE --joints j1,j2,... --states IN.csv --out OUT.csv

IN.csv (header row) holds q1..qn, qd1..qdn, qdd1..qddn, tau1..taun per row, in the order of
--joints (the chain's movable joints, root to tip). Every other movable joint of the URDF is
locked at 0: in Pinocchio with buildReducedModel, in MuJoCo by turning it into a fixed joint
before loading (the same rigid body at q = 0).

OUT.csv (header row) holds, per state row:
  tau1..taun      Pinocchio rnea(q, qd, qdd)
  m11..mnn        Pinocchio crba(q), both triangles
  h1..hn          Pinocchio nonLinearEffects(q, qd)
  g1..gn          Pinocchio computeGeneralizedGravity(q)
  fd1..fdn        Pinocchio aba(q, qd, tau)
  mj1..mjn        MuJoCo qacc from mj_forward(q, qd, qfrc_applied = tau), with armature,
                  damping, friction loss, stiffness zeroed and contacts, limits, equality
                  constraints disabled: the rigid-body forward dynamics alone.

`--bench` instead prints Pinocchio's per-call time of rnea and aba (its own C++ batch loops)
and crba (through the binding, the overhead of a no-op binding call subtracted).

Robot and gravity: Pinocchio's and MuJoCo's defaults, 9.81 m/s² along −z, as the Rust side.
Used by robot/tests/oracle.rs and the dynamics bench; needs `pin` and `mujoco` (.ci/run).
"""
import argparse
import sys
import time
import xml.etree.ElementTree as ET

import numpy as np


def pinocchio_model(urdf_text, joints):
    import pinocchio as pin

    full = pin.buildModelFromXML(urdf_text)
    lock = [
        jid
        for jid in range(1, full.njoints)
        if full.names[jid] not in joints
    ]
    model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
    names = [model.names[i] for i in range(1, model.njoints)]
    if sorted(names) != sorted(joints):
        sys.exit(f"dynamics_oracle: Pinocchio's joints {names} are not the chain {joints}")
    # Column k of the CSV is joint joints[k]; Pinocchio's velocity index for it, and its
    # configuration index and size (2 for a continuous joint: q is stored as cos q, sin q).
    ids = [model.getJointId(j) for j in joints]
    vidx = np.array([model.idx_vs[i] for i in ids])
    qidx = [(model.idx_qs[i], model.nqs[i]) for i in ids]
    return model, vidx, qidx


def pin_config(model, qidx, q):
    qp = np.zeros(model.nq)
    for (iq, nq), x in zip(qidx, q):
        if nq == 2:
            qp[iq], qp[iq + 1] = np.cos(x), np.sin(x)
        else:
            qp[iq] = x
    return qp


def mujoco_model(urdf_text, joints):
    import mujoco

    root = ET.fromstring(urdf_text)
    for j in root.findall("joint"):
        if j.get("name") not in joints and j.get("type") != "fixed":
            j.set("type", "fixed")
        for m in j.findall("mimic"):
            j.remove(m)
    # MuJoCo refuses a moving body without rotational inertia (mjMINVAL), which a point mass
    # is (the paper's arm): give such a link 1e-10 kg·m² about its centre in MuJoCo's copy
    # only. Against M's entries of 1..5 kg·m² that moves qacc by ~1e-10 relative, far inside
    # the 1e-6 the comparison allows.
    # A massless link (a tool frame) needs nothing: MuJoCo accepts it welded to its parent.
    for inertial in root.iter("inertial"):
        inertia, mass = inertial.find("inertia"), inertial.find("mass")
        keys = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")
        if (inertia is not None and mass is not None and float(mass.get("value", "0")) > 0
                and all(float(inertia.get(k, "0")) == 0.0 for k in keys)):
            for k in ("ixx", "iyy", "izz"):
                inertia.set(k, "1e-10")
    # Keep every body (no fusing of fixed joints' bodies is needed for the dynamics, but it
    # keeps the inertias exactly as given) and do not let MuJoCo invent inertias.
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(mj, "compiler", fusestatic="false", inertiafromgeom="false",
                  discardvisual="true", balanceinertia="false")
    model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    model.dof_armature[:] = 0.0
    model.dof_damping[:] = 0.0
    model.dof_frictionloss[:] = 0.0
    model.jnt_stiffness[:] = 0.0
    for flag in ("mjDSBL_CONTACT", "mjDSBL_LIMIT", "mjDSBL_EQUALITY", "mjDSBL_SPRING",
                 "mjDSBL_DAMPER", "mjDSBL_FRICTIONLOSS", "mjDSBL_PASSIVE"):
        # The passive-force flags were renamed across MuJoCo versions; set what exists.
        bit = getattr(mujoco.mjtDisableBit, flag, None)
        if bit is not None:
            model.opt.disableflags |= int(bit)
    qadr = [model.joint(j).qposadr[0] for j in joints]
    vadr = [model.joint(j).dofadr[0] for j in joints]
    if model.nv != len(joints):
        sys.exit(f"dynamics_oracle: MuJoCo has {model.nv} dofs for a {len(joints)}-joint chain")
    return model, np.array(qadr), np.array(vadr)


def evaluate(urdf_text, joints, states):
    import mujoco
    import pinocchio as pin

    n = len(joints)
    model, idx, qidx = pinocchio_model(urdf_text, joints)
    data = model.createData()
    mjm, qadr, vadr = mujoco_model(urdf_text, joints)
    mjd = mujoco.MjData(mjm)
    rows = []
    for s in states:
        q, qd, qdd, tau = (s[k * n:(k + 1) * n] for k in range(4))
        qp = pin_config(model, qidx, q)
        qdp, qddp, taup = (np.zeros(model.nv) for _ in range(3))
        qdp[idx], qddp[idx], taup[idx] = qd, qdd, tau
        t = pin.rnea(model, data, qp, qdp, qddp)[idx]
        m = pin.crba(model, data, qp)
        m = np.triu(m) + np.triu(m, 1).T
        m = m[np.ix_(idx, idx)]
        h = pin.nonLinearEffects(model, data, qp, qdp)[idx]
        g = pin.computeGeneralizedGravity(model, data, qp)[idx]
        fd = pin.aba(model, data, qp, qdp, taup)[idx]
        mjd.qpos[:] = 0.0
        mjd.qvel[:] = 0.0
        mjd.qfrc_applied[:] = 0.0
        mjd.ctrl[:] = 0.0
        mjd.qpos[qadr] = q
        mjd.qvel[vadr] = qd
        mjd.qfrc_applied[vadr] = tau
        mujoco.mj_forward(mjm, mjd)
        mj = mjd.qacc[vadr].copy()
        rows.append(np.concatenate([t, m.ravel(), h, g, fd, mj]))
    return np.array(rows)


def header(n):
    cols = [f"tau{i+1}" for i in range(n)]
    cols += [f"m{i+1}{j+1}" for i in range(n) for j in range(n)]
    for p in ("h", "g", "fd", "mj"):
        cols += [f"{p}{i+1}" for i in range(n)]
    return ",".join(cols)


def bench(urdf_text, joints, states, reps):
    """Per-call ns of Pinocchio's algorithms, best of many rounds (a shared machine disturbs
    most of them).

    RNEA and ABA run in Pinocchio's own C++ batch loops (rneaInParallel, abaInParallel, one
    thread, the states as columns): no Python in the timed loop. CRBA has no batch loop: it is
    timed per call through the binding, minus the binding's overhead measured on a no-op call
    (pin.neutral) in the same run.
    """
    import pinocchio as pin

    model, idx, qidx = pinocchio_model(urdf_text, joints)
    data = model.createData()
    n = len(joints)
    cols = []
    for s in states:
        q, qd, qdd, tau = (s[k * n:(k + 1) * n] for k in range(4))
        qp = pin_config(model, qidx, q)
        qdp, qddp, taup = (np.zeros(model.nv) for _ in range(3))
        qdp[idx], qddp[idx], taup[idx] = qd, qdd, tau
        cols.append((qp, qdp, qddp, taup))
    reps_batch = max(1, 2048 // len(cols))
    Q, V, A, T = (np.asfortranarray(np.tile(np.stack([c[k] for c in cols], axis=1), reps_batch))
                  for k in range(4))
    batch = Q.shape[1]
    pool = pin.ModelPool(model, 1)

    def best_batch(fn, rounds=200):
        best = float("inf")
        for _ in range(rounds):
            t0 = time.perf_counter_ns()
            fn()
            best = min(best, (time.perf_counter_ns() - t0) / batch)
        return best

    def per_call(fn, rounds=40):
        best = float("inf")
        for _ in range(rounds):
            t0 = time.perf_counter_ns()
            for x in cols:
                fn(*x)
            best = min(best, (time.perf_counter_ns() - t0) / len(cols))
        return best

    overhead = per_call(lambda q, v, a, t: pin.neutral(model), rounds=200)
    return {
        "overhead": overhead,
        "rnea": best_batch(lambda: pin.rneaInParallel(1, pool, Q, V, A)),
        "crba": per_call(lambda q, v, a, t: pin.crba(model, data, q), rounds=200) - overhead,
        "aba": best_batch(lambda: pin.abaInParallel(1, pool, Q, V, T)),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--urdf", required=True)
    ap.add_argument("--joints", required=True)
    ap.add_argument("--states", required=True)
    ap.add_argument("--out")
    ap.add_argument("--bench", action="store_true")
    ap.add_argument("--reps", type=int, default=200_000)
    a = ap.parse_args()
    urdf_text = open(a.urdf, encoding="utf-8").read()
    joints = a.joints.split(",")
    states = np.loadtxt(a.states, delimiter=",", skiprows=1, ndmin=2)
    if states.shape[1] != 4 * len(joints):
        sys.exit(f"dynamics_oracle: {a.states} has {states.shape[1]} columns, "
                 f"want {4 * len(joints)}")
    if a.bench:
        import pinocchio as pin
        r = bench(urdf_text, joints, states, a.reps)
        print(f"pinocchio {pin.__version__} " + " ".join(f"{k}={v:.1f}" for k, v in r.items()))
        return
    rows = evaluate(urdf_text, joints, states)
    np.savetxt(a.out, rows, delimiter=",", fmt="%.17g", header=header(len(joints)), comments="")


if __name__ == "__main__":
    main()
