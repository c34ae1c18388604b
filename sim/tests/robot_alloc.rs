//! The n-joint diagnosis allocates nothing inside a tick with every hypothesis on: the payload
//! channel, the contact fit and the friction adaptation run in `RobotObserver::step`, which the
//! fdi process calls once per tick at up to 1 kHz. The observer is driven by the samples of an
//! in-process run that exercises each path (a contact, friction drifting, a real loss), and its
//! diagnosis is checked against the run's so the replay is known to have taken those paths.

use fdi::robot_friction::FrictionAdaptConfig;
use fdi::robot_observer::RobotObserver;
use plant::robot_nuisance::{FrictionDrift, TipContact};
use robot::MAX_JOINTS;
use sim::robot_calibrate::calibrate_observer;
use sim::robot_loop::run_robot;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

mod common;
use common::{friction_panda, loop_config, PANDA};

struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: p was allocated by System with layout l.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn the_observer_with_payload_contact_and_friction_adaptation_never_allocates_in_a_tick() {
    let arm = &PANDA;
    let r = friction_panda();
    let mut base = fdi::robot_observer::RobotObserverModel::uncalibrated(&r, arm.rate_hz);
    base.friction_adapt = Some(FrictionAdaptConfig::default());
    let healthy = loop_config(arm, 1, 6.0, None);
    let mut model = calibrate_observer(&r, &r, &healthy, &base, &[2, 3], 0.5, 0.05)
        .unwrap()
        .model;
    model.contact_max_n = 50.0;
    model.payload_max_kg = arm.rated_kg;

    // A horizontal 19 N push at the tip (a payload cannot explain it) over 2.0–2.3 s, friction drifting −20 % over the run, and a real
    // loss of half of joint 4's torque from 4 s.
    let mut cfg = loop_config(arm, 1, 6.0, None);
    cfg.plant.nuisance.contacts = vec![TipContact {
        force: [15.0, 12.0, 0.0],
        start_s: 2.0,
        duration_s: 0.3,
    }];
    cfg.plant.nuisance.friction_drift = Some(FrictionDrift {
        change: -0.2,
        over_s: 6.0,
    });
    cfg.plant.faults = common::faults(Some((3, 0.5)), 4.0);
    cfg.fdi = Some(model.clone());
    cfg.trace = true;
    let run = run_robot(r.clone(), r.clone(), &cfg).unwrap();
    let d = run.diagnosis.unwrap();
    let tr = run.trace.unwrap();
    assert!(!d.contacts.is_empty(), "the run saw no contact: {d:?}");
    let first_iso = d.isolations.first().copied();
    assert_eq!(first_iso.map(|i| i.1), Some(3), "{d:?}");

    let n = r.dof();
    let mut obs = RobotObserver::new(r, model, arm.rate_hz).unwrap();
    // The trace is joint-major; the observer takes one tick's n values at a time.
    let ticks = tr.t.len();
    let tick_major = |rows: &[Vec<f64>]| -> Vec<[f64; MAX_JOINTS]> {
        (0..ticks)
            .map(|k| std::array::from_fn(|j| if j < n { rows[j][k] } else { 0.0 }))
            .collect()
    };
    let (q, qd, tau) = (tick_major(&tr.q), tick_major(&tr.qd), tick_major(&tr.tau));
    let (mut contact_s, mut iso, mut adapted) = (None, None, false);
    let before = ALLOCS.load(Ordering::Relaxed);
    for k in 0..ticks {
        let tau_prev = (k > 0).then(|| &tau[k - 1][..n]);
        let out = obs.step(tr.t[k], &q[k][..n], &qd[k][..n], tau_prev);
        if contact_s.is_none() {
            contact_s = out.contact_s;
        }
        if iso.is_none() {
            iso = out.isolated.map(|j| (tr.t[k], j));
        }
        adapted |= out.friction_delta[..n]
            .iter()
            .any(|f| f[0] != 0.0 || f[1] != 0.0);
    }
    let allocs = ALLOCS.load(Ordering::Relaxed) - before;
    assert_eq!(allocs, 0, "{allocs} allocations in {ticks} observer ticks");
    // The replay took the run's paths: the same contact, the same first isolation, and the
    // friction adaptation moved.
    assert_eq!(contact_s, Some(d.contacts[0].0), "contact");
    assert_eq!(iso, first_iso.map(|(t, j, _)| (t, j)), "first isolation");
    assert!(adapted, "the friction adaptation never moved");
}
