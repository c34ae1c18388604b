//! The kinematic chain root → tip out of a checked URDF tree.
//!
//! - The tip is the named link, or by default the leaf whose path from the root crosses the
//!   most movable joints (the first such leaf in document order on a tie).
//! - Fixed joints on the path are merged: their transforms fold into the next movable joint's
//!   placement (or into the tip offset), their links' inertia into the body before them.
//! - Everything off the path (gripper fingers, sensor frames, a second arm) is held at q = 0
//!   and its inertia is lumped into the chain body it hangs from; what hangs from the root is
//!   part of the fixed base and carries no dynamics.

use crate::error::RobotError;
use crate::spatial::{Inertia, Iso, V3};
use crate::urdf::{Tree, UrdfJointType};
use crate::{JointInfo, JointKind, LinkInfo, MAX_JOINTS};

/// One moving body: the movable joint and everything rigidly attached after it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Body {
    /// The joint frame at q = 0 in the previous body's frame (fixed joints folded in).
    pub tree: Iso,
    /// Unit joint axis in the joint (= body) frame.
    pub axis: V3,
    pub prismatic: bool,
    /// All the inertia lumped into this body, about the body frame's origin.
    pub inertia: Inertia,
}

pub(crate) struct Chain {
    pub bodies: Vec<Body>,
    pub joints: Vec<JointInfo>,
    pub links: Vec<LinkInfo>,
    pub tip: String,
    /// The tip link's frame in the last body's frame.
    pub tip_offset: Iso,
}

fn movable(k: UrdfJointType) -> bool {
    matches!(
        k,
        UrdfJointType::Revolute | UrdfJointType::Continuous | UrdfJointType::Prismatic
    )
}

/// The leaf with the most movable joints on its path from the root (first on a tie).
fn deepest_leaf(t: &Tree) -> usize {
    let mut best: Option<(usize, usize)> = None;
    // Depth-first in document order, so that ties go to the first leaf a reader meets.
    let mut stack = vec![(t.root, 0usize)];
    while let Some((l, depth)) = stack.pop() {
        if t.children[l].is_empty() && best.is_none_or(|(_, d)| depth > d) {
            best = Some((l, depth));
        }
        for &j in t.children[l].iter().rev() {
            let jt = &t.joints[j];
            stack.push((jt.child, depth + movable(jt.kind) as usize));
        }
    }
    best.map_or(t.root, |(l, _)| l)
}

pub(crate) fn extract(t: &Tree, tip: Option<&str>, source: &str) -> Result<Chain, RobotError> {
    let err = |reason: String| RobotError::Model {
        source_name: source.into(),
        reason,
    };
    let tip_link = match tip {
        Some(name) => t.links.iter().position(|l| l.name == name).ok_or_else(|| {
            let names: Vec<&str> = t.links.iter().map(|l| l.name.as_str()).collect();
            err(format!(
                "tip link '{name}' does not exist (links: {})",
                names.join(", ")
            ))
        })?,
        None => deepest_leaf(t),
    };
    // The path root → tip, as joint indices.
    let mut path = Vec::new();
    let mut l = tip_link;
    while let Some(j) = t.parent_joint[l] {
        path.push(j);
        l = t.joints[j].parent;
    }
    path.reverse();
    let n = path.iter().filter(|&&j| movable(t.joints[j].kind)).count();
    if n == 0 {
        return Err(err(format!(
            "no movable joint (revolute, continuous, prismatic) between the root '{}' and the \
             tip '{}'",
            t.links[t.root].name, t.links[tip_link].name
        )));
    }
    if n > MAX_JOINTS {
        return Err(err(format!(
            "the chain to '{}' has {n} movable joints; at most {MAX_JOINTS} are supported",
            t.links[tip_link].name
        )));
    }
    // Which body each link rides on, and where its frame sits in that body's frame. Bodies are
    // numbered 1..=n here; 0 is the fixed base.
    let mut chain_joint = vec![false; t.joints.len()];
    let mut body_of_joint = vec![0usize; t.joints.len()];
    let mut k = 0;
    for &j in &path {
        if movable(t.joints[j].kind) {
            k += 1;
            chain_joint[j] = true;
            body_of_joint[j] = k;
        }
    }
    let mut owner = vec![(0usize, Iso::identity()); t.links.len()];
    let mut stack = vec![t.root];
    while let Some(pl) = stack.pop() {
        let (b, at) = owner[pl];
        for &j in &t.children[pl] {
            let jt = &t.joints[j];
            owner[jt.child] = if chain_joint[j] {
                (body_of_joint[j], Iso::identity())
            } else {
                (b, at.then(&jt.origin))
            };
            stack.push(jt.child);
        }
    }
    // Body placements: a movable joint's origin composed after the fixed joints since the
    // previous body.
    let mut bodies = Vec::with_capacity(n);
    let mut joints = Vec::with_capacity(n);
    let mut acc = Iso::identity();
    for &j in &path {
        let jt = &t.joints[j];
        let at = acc.then(&jt.origin);
        if !movable(jt.kind) {
            if !matches!(jt.kind, UrdfJointType::Fixed) {
                return Err(RobotError::Element {
                    source_name: source.into(),
                    element: format!("<joint name=\"{}\">", jt.name),
                    reason: format!(
                        "type {:?} on the chain: only revolute, continuous, prismatic and \
                         fixed joints are supported (a fixed-base serial arm)",
                        jt.kind
                    )
                    .to_lowercase(),
                });
            }
            acc = at;
            continue;
        }
        if let Some(m) = &jt.mimic {
            return Err(RobotError::Element {
                source_name: source.into(),
                element: format!("<joint name=\"{}\">", jt.name),
                reason: format!(
                    "mimics '{m}': a mimic joint on the chain is not supported (choose a tip \
                     before it)"
                ),
            });
        }
        acc = Iso::identity();
        bodies.push(Body {
            tree: at,
            axis: jt.axis,
            prismatic: jt.kind == UrdfJointType::Prismatic,
            inertia: Inertia::ZERO,
        });
        let kind = match jt.kind {
            UrdfJointType::Revolute => JointKind::Revolute,
            UrdfJointType::Continuous => JointKind::Continuous,
            _ => JointKind::Prismatic,
        };
        let limit = |x: f64| (x.is_finite() && x > 0.0).then_some(x);
        joints.push(JointInfo {
            name: jt.name.clone(),
            kind,
            axis: [jt.axis.x, jt.axis.y, jt.axis.z],
            lower: jt.lower,
            upper: jt.upper,
            velocity_limit: limit(jt.velocity),
            effort_limit: limit(jt.effort),
            damping: jt.damping,
            friction: jt.friction,
            parent_link: t.links[jt.parent].name.clone(),
            child_link: t.links[jt.child].name.clone(),
        });
    }
    let mut links = Vec::with_capacity(t.links.len());
    for (li, link) in t.links.iter().enumerate() {
        let (b, at) = owner[li];
        if b > 0 && (link.mass > 0.0 || link.inertia.abs().max() > 0.0) {
            let com = at.then(&link.com);
            let ic = com.rot * link.inertia * com.rot.transpose();
            let lump = Inertia::from_com(link.mass, &com.pos, &ic);
            bodies[b - 1].inertia = bodies[b - 1].inertia.add(&lump);
        }
        links.push(LinkInfo {
            name: link.name.clone(),
            mass: link.mass,
            body: (b > 0).then(|| b - 1),
        });
    }
    Ok(Chain {
        bodies,
        joints,
        links,
        tip: t.links[tip_link].name.clone(),
        tip_offset: acc,
    })
}
