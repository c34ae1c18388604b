//! No dynamics call allocates: the n-joint plant and controller run them inside the tick.

use robot::shipped::SHIPPED;
use robot::{Options, Robot, Workspace, MAX_JOINTS};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(l) }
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
fn no_dynamics_call_allocates() {
    let robots: Vec<Robot> = SHIPPED
        .iter()
        .map(|s| Robot::shipped(s.name, &Options::default()).unwrap())
        .collect();
    let mut ws = Workspace::new();
    let q = [0.3; MAX_JOINTS];
    let qd = [-0.2; MAX_JOINTS];
    let x = [0.7; MAX_JOINTS];
    let mut out = [0.0; MAX_JOINTS];
    let mut m = [0.0; MAX_JOINTS * MAX_JOINTS];
    let before = ALLOCS.load(Ordering::Relaxed);
    let mut sum = 0.0;
    for r in &robots {
        let n = r.dof();
        for _ in 0..100 {
            r.inverse_dynamics(&mut ws, &q[..n], &qd[..n], &x[..n], &mut out[..n]);
            r.mass_matrix(&mut ws, &q[..n], &mut m[..n * n]);
            r.bias(&mut ws, &q[..n], &qd[..n], &mut out[..n]);
            r.gravity_torque(&mut ws, &q[..n], &mut out[..n]);
            r.forward_dynamics(&mut ws, &q[..n], &qd[..n], &x[..n], &mut out[..n]);
            r.forward_dynamics_cholesky(&mut ws, &q[..n], &qd[..n], &x[..n], &mut out[..n]);
            sum += r.tip_pose(&mut ws, &q[..n]).translation[0];
            sum += r.center_of_mass(&mut ws, &q[..n]).1;
            sum += out[0] + m[0];
        }
    }
    let allocs = ALLOCS.load(Ordering::Relaxed) - before;
    assert!(sum.is_finite());
    assert_eq!(allocs, 0, "{allocs} allocations in 2 400 dynamics calls");
}
