//! Serial-arm models from URDF, and their rigid-body dynamics.
//!
//! [`Robot`] is a fixed-base kinematic chain from the URDF's root link to a tip link, with
//! revolute, continuous and prismatic joints (fixed joints merged, off-chain links lumped; see
//! `chain.rs`). Its dynamics run on a [`Workspace`] the caller owns, sized for [`MAX_JOINTS`]:
//! after loading, no call allocates. Vectors are `&[f64]` of length [`Robot::dof`]; matrices
//! are row-major `&mut [f64]` of length dof².
//!
//! - [`Robot::inverse_dynamics`] (RNEA): τ = M(q)q̈ + C(q, q̇)q̇ + g(q)
//! - [`Robot::mass_matrix`] (CRBA): M(q)
//! - [`Robot::bias`]: h(q, q̇) = C(q, q̇)q̇ + g(q); [`Robot::gravity_torque`]: g(q)
//! - [`Robot::forward_dynamics`] (ABA) and [`Robot::forward_dynamics_cholesky`]:
//!   q̈ = M⁻¹(τ − h)
//! - [`Robot::tip_pose`]: the tip frame in the root frame
//!
//! These are the rigid-body terms only: the URDF's joint damping and friction are kept in
//! [`JointInfo`] for the plant to apply, as Pinocchio and MuJoCo keep them apart too.
//! docs/ROBOTS.md has the conventions and the figures checked against Pinocchio and MuJoCo.

mod aba;
mod chain;
mod crba;
mod error;
mod kinematics;
mod payload;
mod rnea;
pub mod shipped;
mod spatial;
mod urdf;

pub use error::RobotError;

use chain::Body;
use spatial::{ArtInertia, Force, Inertia, Iso, Motion, Xform, V3};

/// The most movable joints a chain may have. Every per-joint buffer of the stack is sized by
/// it (the wire samples too), so it is a small constant: a 7-joint arm plus a gripper or a rail.
pub const MAX_JOINTS: usize = 8;

/// Standard gravity along −z of the root frame, the URDF convention.
pub const DEFAULT_GRAVITY: [f64; 3] = [0.0, 0.0, -9.81];

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    Revolute,
    /// A revolute joint without position limits: its dynamics are 2π-periodic in q.
    Continuous,
    Prismatic,
}

impl JointKind {
    pub fn as_str(self) -> &'static str {
        match self {
            JointKind::Revolute => "revolute",
            JointKind::Continuous => "continuous",
            JointKind::Prismatic => "prismatic",
        }
    }
}

/// One movable joint of the chain, as the URDF gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct JointInfo {
    pub name: String,
    pub kind: JointKind,
    /// Unit axis in the joint frame.
    pub axis: [f64; 3],
    /// Position limits (rad or m); ±∞ for a continuous joint.
    pub lower: f64,
    pub upper: f64,
    /// `<limit velocity>` (rad/s or m/s), None where absent or 0.
    pub velocity_limit: Option<f64>,
    /// `<limit effort>` (N·m or N), None where absent or 0.
    pub effort_limit: Option<f64>,
    /// `<dynamics damping>` (N·m·s/rad or N·s/m) and `friction` (N·m or N).
    pub damping: f64,
    pub friction: f64,
    pub parent_link: String,
    pub child_link: String,
}

/// The velocity (rad/s or m/s) over which a joint's Coulomb friction rises to its full value:
/// a sign function would make an integrator chatter at every velocity reversal.
pub const COULOMB_SMOOTHING: f64 = 0.01;

impl JointInfo {
    /// The URDF's `<dynamics>` friction at velocity `qd`: viscous damping plus Coulomb friction
    /// smoothed by a tanh over ±[`COULOMB_SMOOTHING`]. The plant applies it; a diagnosis that
    /// trusts the URDF subtracts it.
    #[inline]
    pub fn friction_torque(&self, qd: f64) -> f64 {
        self.damping * qd + self.friction * (qd / COULOMB_SMOOTHING).tanh()
    }
}

/// One URDF link and the chain body its inertia is lumped into (None: the fixed base).
#[derive(Debug, Clone, PartialEq)]
pub struct LinkInfo {
    pub name: String,
    pub mass: f64,
    pub body: Option<usize>,
}

/// How to cut the chain out of the URDF.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// The tip link; None: the leaf with the most movable joints from the root.
    pub tip: Option<String>,
    /// Gravity in the root frame (m/s²).
    pub gravity: [f64; 3],
}

impl Default for Options {
    fn default() -> Self {
        Self {
            tip: None,
            gravity: DEFAULT_GRAVITY,
        }
    }
}

/// A position and orientation: `rotation` is row-major and maps the frame's coordinates into
/// the root frame's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
}

/// A serial chain loaded from a URDF. Immutable after loading; share it between threads.
#[derive(Debug, Clone)]
pub struct Robot {
    name: String,
    source: String,
    urdf_crc32: u32,
    root: String,
    tip: String,
    joints: Vec<JointInfo>,
    links: Vec<LinkInfo>,
    gravity: V3,
    bodies: Vec<Body>,
    tip_offset: Iso,
    /// A fingerprint of the bodies' joint frames and axes: what a workspace's cached
    /// placements were computed for (the payload variants change inertia only and share it).
    kinematics: u64,
}

/// Scratch space for the dynamics of any robot of up to [`MAX_JOINTS`] joints. Create one per
/// thread at start-up; the calls only write into it.
#[derive(Debug, Clone)]
pub struct Workspace {
    x: [Xform; MAX_JOINTS],
    // The q (bits) and robot `x` holds the placements of: the plant's q̈ takes h, g and the
    // ABA at one q, the observer M and h, and each pass's placements cost a sin_cos and a 3×3
    // product per joint (a quarter of a Panda loop's time, `perf`). 0: none yet.
    x_q: [u64; MAX_JOINTS],
    x_of: u64,
    c: [Motion; MAX_JOINTS],
    f: [Force; MAX_JOINTS],
    ic: [Inertia; MAX_JOINTS],
    ia: [ArtInertia; MAX_JOINTS],
    pa: [Force; MAX_JOINTS],
    u: [Force; MAX_JOINTS],
    d: [f64; MAX_JOINTS],
    uu: [f64; MAX_JOINTS],
}

impl Default for Workspace {
    fn default() -> Self {
        Self {
            x: [Xform::IDENTITY; MAX_JOINTS],
            x_q: [0; MAX_JOINTS],
            x_of: 0,
            c: [Motion::ZERO; MAX_JOINTS],
            f: [Force::ZERO; MAX_JOINTS],
            ic: [Inertia::ZERO; MAX_JOINTS],
            ia: [ArtInertia::ZERO; MAX_JOINTS],
            pa: [Force::ZERO; MAX_JOINTS],
            u: [Force::ZERO; MAX_JOINTS],
            d: [0.0; MAX_JOINTS],
            uu: [0.0; MAX_JOINTS],
        }
    }
}

impl Workspace {
    pub fn new() -> Self {
        Self::default()
    }
}

const ZEROS: [f64; MAX_JOINTS] = [0.0; MAX_JOINTS];

/// A hash of the joint count and each body's joint frame, axis and type: never 0 (a fresh
/// workspace's "no placements"). It only has to agree within one process.
fn kinematics_fingerprint(bodies: &[Body]) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::hash::DefaultHasher::new();
    bodies.len().hash(&mut h);
    for b in bodies {
        let t = &b.tree;
        for v in t.rot.iter().chain(t.pos.iter()).chain(b.axis.iter()) {
            v.to_bits().hash(&mut h);
        }
        b.prismatic.hash(&mut h);
    }
    h.finish() | 1
}

impl Robot {
    /// Loads `path` (a URDF file).
    pub fn from_urdf_file(path: &std::path::Path, opts: &Options) -> Result<Robot, RobotError> {
        let text = std::fs::read_to_string(path).map_err(|e| RobotError::Read {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_urdf_str(&text, &path.display().to_string(), opts)
    }

    /// Loads URDF text; `source_name` is what the errors call it (a path or a robot name).
    pub fn from_urdf_str(
        text: &str,
        source_name: &str,
        opts: &Options,
    ) -> Result<Robot, RobotError> {
        let tree = urdf::parse(text, source_name)?;
        let c = chain::extract(&tree, opts.tip.as_deref(), source_name)?;
        if !opts.gravity.iter().all(|g| g.is_finite()) {
            return Err(RobotError::Model {
                source_name: source_name.into(),
                reason: format!("gravity {:?} is not finite", opts.gravity),
            });
        }
        let robot = Robot {
            name: tree.name.clone(),
            source: source_name.into(),
            urdf_crc32: crc32fast::hash(text.as_bytes()),
            root: tree.links[tree.root].name.clone(),
            tip: c.tip,
            joints: c.joints,
            links: c.links,
            gravity: V3::from(opts.gravity),
            kinematics: kinematics_fingerprint(&c.bodies),
            bodies: c.bodies,
            tip_offset: c.tip_offset,
        };
        robot.check_mass_matrix()?;
        Ok(robot)
    }

    /// A chain that moves no mass about some joint has a singular M(q): refuse it at load
    /// time, naming the joint, rather than hand the plant a division by zero.
    fn check_mass_matrix(&self) -> Result<(), RobotError> {
        let n = self.dof();
        let mut ws = Workspace::new();
        let mut m = [0.0; MAX_JOINTS * MAX_JOINTS];
        // q = 0 can be a singular pose for a joint whose axis meets every mass after it only
        // there; a generic pose tells a structural zero from a pose-dependent one.
        let mut q = [0.0; MAX_JOINTS];
        for (i, qi) in q.iter_mut().enumerate().take(n) {
            let j = &self.joints[i];
            let mid = if j.lower.is_finite() && j.upper.is_finite() {
                0.5 * (j.lower + j.upper)
            } else {
                0.0
            };
            *qi = mid + 0.1 + 0.07 * i as f64;
        }
        self.mass_matrix(&mut ws, &q[..n], &mut m[..n * n]);
        if let Err(i) = crba::cholesky_in_place(&mut m[..n * n], n) {
            return Err(RobotError::Model {
                source_name: self.source.clone(),
                reason: format!(
                    "the mass matrix is singular at joint '{}': no link after it has mass or \
                     inertia about its axis",
                    self.joints[i].name
                ),
            });
        }
        Ok(())
    }

    pub fn name(&self) -> &str {
        &self.name
    }
    /// The path or name this robot was loaded from.
    pub fn source(&self) -> &str {
        &self.source
    }
    /// CRC-32 (IEEE) of the URDF text it was loaded from: what a model fitted on this robot
    /// records, so that a model for an edited URDF of the same name is told apart (an identity
    /// check, not a security one).
    pub fn urdf_crc32(&self) -> u32 {
        self.urdf_crc32
    }
    pub fn root_link(&self) -> &str {
        &self.root
    }
    pub fn tip_link(&self) -> &str {
        &self.tip
    }
    /// Number of movable joints of the chain.
    pub fn dof(&self) -> usize {
        self.bodies.len()
    }
    pub fn joints(&self) -> &[JointInfo] {
        &self.joints
    }
    /// Every link of the URDF, in document order.
    pub fn links(&self) -> &[LinkInfo] {
        &self.links
    }
    /// Mass of every link of the URDF, the fixed base's included (kg).
    pub fn total_mass(&self) -> f64 {
        self.links.iter().map(|l| l.mass).sum()
    }
    /// Mass the joints move (kg): the lumped bodies.
    pub fn moving_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.inertia.m).sum()
    }
    pub fn gravity(&self) -> [f64; 3] {
        [self.gravity.x, self.gravity.y, self.gravity.z]
    }

    #[inline]
    fn check_len(&self, what: &str, x: &[f64], len: usize) {
        assert_eq!(
            x.len(),
            len,
            "{what} has {} entries for a {}-joint robot",
            x.len(),
            self.dof()
        );
    }

    /// Fills `ws.x[..n]` with every joint's placement at q, unless it holds them already for
    /// this q (bit for bit) and these kinematics: the cached values are the same bits the
    /// computation gives.
    fn placements(&self, ws: &mut Workspace, q: &[f64]) {
        let n = self.dof();
        let cached =
            ws.x_of == self.kinematics && ws.x_q[..n].iter().zip(q).all(|(b, q)| *b == q.to_bits());
        if cached {
            return;
        }
        for (i, &qi) in q.iter().enumerate().take(n) {
            ws.x[i] = self.placement(i, qi);
            ws.x_q[i] = qi.to_bits();
        }
        ws.x_of = self.kinematics;
    }

    /// Joint placement of body `i` at q (parent → child).
    #[inline]
    fn placement(&self, i: usize, q: f64) -> Xform {
        let b = &self.bodies[i];
        if b.prismatic {
            Xform {
                e: b.tree.rot.transpose(),
                r: b.tree.pos + b.tree.rot * (b.axis * q),
            }
        } else {
            let rot = b.tree.rot * spatial::axis_angle(&b.axis, q);
            Xform {
                e: rot.transpose(),
                r: b.tree.pos,
            }
        }
    }

    /// The joint's motion subspace S (a unit motion along or about the axis).
    #[inline]
    fn subspace(&self, i: usize) -> Motion {
        let b = &self.bodies[i];
        if b.prismatic {
            Motion {
                w: V3::zeros(),
                v: b.axis,
            }
        } else {
            Motion {
                w: b.axis,
                v: V3::zeros(),
            }
        }
    }

    /// Sᵀ f without forming S.
    #[inline]
    fn project(&self, i: usize, f: &Force) -> f64 {
        let b = &self.bodies[i];
        if b.prismatic {
            b.axis.dot(&f.f)
        } else {
            b.axis.dot(&f.n)
        }
    }

    /// g(q): the joint torques that hold the arm still against gravity.
    pub fn gravity_torque(&self, ws: &mut Workspace, q: &[f64], g: &mut [f64]) {
        let n = self.dof();
        self.inverse_dynamics(ws, q, &ZEROS[..n], &ZEROS[..n], g);
    }

    /// h(q, q̇) = C(q, q̇)q̇ + g(q).
    pub fn bias(&self, ws: &mut Workspace, q: &[f64], qd: &[f64], h: &mut [f64]) {
        let n = self.dof();
        self.inverse_dynamics(ws, q, qd, &ZEROS[..n], h);
    }
}
