//! URDF text → the project's own description of the kinematic tree, checked.
//!
//! `urdf-rs` does the XML; everything after this module sees only [`Tree`], so no urdf-rs type
//! reaches the rest of the stack. The checks here are the ones a URDF parser does not make:
//! references to links that do not exist, a link with two parents or a cycle (a loop), several
//! roots, non-finite or negative values.

use crate::error::RobotError;
use crate::spatial::{rpy, Iso, M3, V3};
use std::collections::HashMap;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UrdfJointType {
    Revolute,
    Continuous,
    Prismatic,
    Fixed,
    Floating,
    Planar,
    Spherical,
}

#[derive(Debug, Clone)]
pub struct UrdfLink {
    pub name: String,
    pub mass: f64,
    /// Centre-of-mass frame in the link frame (URDF `<inertial><origin>`).
    pub com: Iso,
    /// Inertia about the centre of mass, in the centre-of-mass frame.
    pub inertia: M3,
}

#[derive(Debug, Clone)]
pub struct UrdfJoint {
    pub name: String,
    pub kind: UrdfJointType,
    pub parent: usize,
    pub child: usize,
    pub origin: Iso,
    pub axis: V3,
    pub lower: f64,
    pub upper: f64,
    pub effort: f64,
    pub velocity: f64,
    pub damping: f64,
    pub friction: f64,
    pub mimic: Option<String>,
}

/// A checked kinematic tree: every link but the root has exactly one parent joint.
#[derive(Debug, Clone)]
pub struct Tree {
    pub name: String,
    pub links: Vec<UrdfLink>,
    pub joints: Vec<UrdfJoint>,
    pub root: usize,
    /// Joint index whose child is link i (None for the root).
    pub parent_joint: Vec<Option<usize>>,
    /// Joint indices whose parent is link i, in document order.
    pub children: Vec<Vec<usize>>,
}

fn finite3(v: [f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

pub fn parse(text: &str, source_name: &str) -> Result<Tree, RobotError> {
    let robot = urdf_rs::read_from_string(text).map_err(|e| RobotError::Parse {
        source_name: source_name.to_string(),
        reason: e.to_string().replace('\n', " "),
    })?;
    let elem = |element: String, reason: String| RobotError::Element {
        source_name: source_name.to_string(),
        element,
        reason,
    };
    if robot.links.is_empty() {
        return Err(RobotError::Model {
            source_name: source_name.into(),
            reason: "the URDF has no <link>".into(),
        });
    }
    let mut index: HashMap<&str, usize> = HashMap::new();
    let mut links = Vec::with_capacity(robot.links.len());
    for (i, l) in robot.links.iter().enumerate() {
        let what = format!("<link name=\"{}\">", l.name);
        if index.insert(l.name.as_str(), i).is_some() {
            return Err(elem(what, "a second link of this name".into()));
        }
        let inr = &l.inertial;
        let it = &inr.inertia;
        let vals = [it.ixx, it.ixy, it.ixz, it.iyy, it.iyz, it.izz];
        if !inr.mass.value.is_finite() || inr.mass.value < 0.0 {
            return Err(elem(
                what,
                format!("<mass value> is {}: must be finite and ≥ 0", inr.mass.value),
            ));
        }
        if !vals.iter().all(|x| x.is_finite())
            || !finite3(inr.origin.xyz.0)
            || !finite3(inr.origin.rpy.0)
        {
            return Err(elem(what, "a non-finite value in <inertial>".into()));
        }
        let ic = M3::new(
            it.ixx, it.ixy, it.ixz, it.ixy, it.iyy, it.iyz, it.ixz, it.iyz, it.izz,
        );
        let [r, p, y] = inr.origin.rpy.0;
        links.push(UrdfLink {
            name: l.name.clone(),
            mass: inr.mass.value,
            com: Iso {
                rot: rpy(r, p, y),
                pos: V3::from(inr.origin.xyz.0),
            },
            inertia: ic,
        });
    }
    let mut joints = Vec::with_capacity(robot.joints.len());
    let mut parent_joint: Vec<Option<usize>> = vec![None; links.len()];
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); links.len()];
    let mut names: HashMap<&str, ()> = HashMap::new();
    for (ji, j) in robot.joints.iter().enumerate() {
        let what = format!("<joint name=\"{}\">", j.name);
        if names.insert(j.name.as_str(), ()).is_some() {
            return Err(elem(what, "a second joint of this name".into()));
        }
        let find = |name: &str, role: &str| {
            index.get(name).copied().ok_or_else(|| {
                elem(
                    what.clone(),
                    format!("<{role} link=\"{name}\"> names no <link> of this URDF"),
                )
            })
        };
        let parent = find(&j.parent.link, "parent")?;
        let child = find(&j.child.link, "child")?;
        if let Some(other) = parent_joint[child] {
            return Err(elem(
                what,
                format!(
                    "link '{}' is already the child of joint '{}': a link has one parent in a \
                     tree (this URDF has a loop)",
                    j.child.link, robot.joints[other].name
                ),
            ));
        }
        parent_joint[child] = Some(ji);
        children[parent].push(ji);
        use urdf_rs::JointType as T;
        let kind = match j.joint_type {
            T::Revolute => UrdfJointType::Revolute,
            T::Continuous => UrdfJointType::Continuous,
            T::Prismatic => UrdfJointType::Prismatic,
            T::Fixed => UrdfJointType::Fixed,
            T::Floating => UrdfJointType::Floating,
            T::Planar => UrdfJointType::Planar,
            T::Spherical => UrdfJointType::Spherical,
        };
        if !finite3(j.origin.xyz.0) || !finite3(j.origin.rpy.0) || !finite3(j.axis.xyz.0) {
            return Err(elem(
                what,
                "a non-finite value in <origin> or <axis>".into(),
            ));
        }
        let axis = V3::from(j.axis.xyz.0);
        let moves = matches!(
            kind,
            UrdfJointType::Revolute | UrdfJointType::Continuous | UrdfJointType::Prismatic
        );
        if moves && axis.norm() < 1e-12 {
            return Err(elem(what, "<axis xyz> is the zero vector".into()));
        }
        let (lower, upper) = match kind {
            UrdfJointType::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
            _ => (j.limit.lower, j.limit.upper),
        };
        if moves && kind != UrdfJointType::Continuous && lower > upper {
            return Err(elem(
                what,
                format!("<limit lower=\"{lower}\"> is above upper=\"{upper}\""),
            ));
        }
        let dynamics = j.dynamics.as_ref();
        let [r, p, y] = j.origin.rpy.0;
        joints.push(UrdfJoint {
            name: j.name.clone(),
            kind,
            parent,
            child,
            origin: Iso {
                rot: rpy(r, p, y),
                pos: V3::from(j.origin.xyz.0),
            },
            axis: if moves { axis.normalize() } else { axis },
            lower,
            upper,
            effort: j.limit.effort,
            velocity: j.limit.velocity,
            damping: dynamics.map_or(0.0, |d| d.damping),
            friction: dynamics.map_or(0.0, |d| d.friction),
            mimic: j.mimic.as_ref().map(|m| m.joint.clone()),
        });
    }
    let roots: Vec<usize> = (0..links.len())
        .filter(|&i| parent_joint[i].is_none())
        .collect();
    let model_err = |reason: String| RobotError::Model {
        source_name: source_name.into(),
        reason,
    };
    let root = match roots.as_slice() {
        [] => {
            return Err(model_err(
                "every link has a parent joint: the joints form a loop".into(),
            ))
        }
        [r] => *r,
        many => {
            let names: Vec<&str> = many.iter().map(|&i| links[i].name.as_str()).collect();
            return Err(model_err(format!(
                "{} root links ({}): a URDF is one tree with one root",
                names.len(),
                names.join(", ")
            )));
        }
    };
    // One root and one parent per link: a link not reached from the root sits on a cycle.
    let mut seen = vec![false; links.len()];
    let mut stack = vec![root];
    while let Some(l) = stack.pop() {
        seen[l] = true;
        stack.extend(children[l].iter().map(|&j| joints[j].child));
    }
    if let Some(l) = seen.iter().position(|s| !s) {
        return Err(model_err(format!(
            "link '{}' is not reachable from the root '{}': its joints form a loop",
            links[l].name, links[root].name
        )));
    }
    Ok(Tree {
        name: robot.name,
        links,
        joints,
        root,
        parent_joint,
        children,
    })
}
