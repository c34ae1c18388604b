//! The robots shipped in `robots/`, embedded so that a name works from any directory.

use crate::{Options, Robot, RobotError};

/// A robot shipped with the project: its URDF text and the tip link it is used with.
#[derive(Debug, Clone, Copy)]
pub struct Shipped {
    pub name: &'static str,
    /// The file under `robots/` the text is embedded from.
    pub file: &'static str,
    pub urdf: &'static str,
    pub tip: &'static str,
    pub description: &'static str,
}

pub const SHIPPED: &[Shipped] = &[
    Shipped {
        name: "paper-2link",
        file: "robots/paper-2link.urdf",
        urdf: include_str!("../../robots/paper-2link.urdf"),
        tip: "tip",
        description: "the paper's two-link planar arm, point masses (eq. 6)",
    },
    Shipped {
        name: "panda",
        file: "robots/panda.urdf",
        urdf: include_str!("../../robots/panda.urdf"),
        tip: "panda_hand_tcp",
        description: "Franka Emika Panda, 7 joints, hand and fingers lumped",
    },
    Shipped {
        name: "ur5",
        file: "robots/ur5.urdf",
        urdf: include_str!("../../robots/ur5.urdf"),
        tip: "tool0",
        description: "Universal Robots UR5, 6 joints",
    },
];

pub fn find(name: &str) -> Result<&'static Shipped, RobotError> {
    SHIPPED
        .iter()
        .find(|s| s.name == name)
        .ok_or_else(|| RobotError::UnknownShipped {
            name: name.into(),
            known: SHIPPED
                .iter()
                .map(|s| s.name)
                .collect::<Vec<_>>()
                .join(", "),
        })
}

impl Robot {
    /// A shipped robot by name, with its own tip unless `opts.tip` names another.
    pub fn shipped(name: &str, opts: &Options) -> Result<Robot, RobotError> {
        let s = find(name)?;
        let mut o = opts.clone();
        if o.tip.is_none() {
            o.tip = Some(s.tip.into());
        }
        Robot::from_urdf_str(s.urdf, s.file, &o)
    }
}
