//! Bad input: each is one error naming the file and the element, never a panic.

use robot::{Options, Robot, MAX_JOINTS};

fn load(text: &str) -> String {
    Robot::from_urdf_str(text, "test.urdf", &Options::default())
        .unwrap_err()
        .to_string()
}

fn link(name: &str) -> String {
    format!(
        r#"<link name="{name}"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
           <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>"#
    )
}

fn joint(name: &str, kind: &str, parent: &str, child: &str) -> String {
    format!(
        r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>
           <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>
           <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>"#
    )
}

#[test]
fn missing_file_names_the_path() {
    let e = Robot::from_urdf_file(
        std::path::Path::new("/nonexistent/arm.urdf"),
        &Options::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.starts_with("cannot read /nonexistent/arm.urdf:"), "{e}");
}

#[test]
fn not_xml_is_a_parse_error_naming_the_source() {
    let e = load("<robot name=\"x\"><link name=\"a\"></robot");
    assert!(e.starts_with("test.urdf: not a valid URDF:"), "{e}");
}

#[test]
fn a_loop_is_refused_naming_the_joint_and_link() {
    let t = format!(
        "<robot name=\"r\">{}{}{}{}{}{}</robot>",
        link("a"),
        link("b"),
        link("c"),
        joint("j1", "revolute", "a", "b"),
        joint("j2", "revolute", "b", "c"),
        joint("j3", "revolute", "a", "c"),
    );
    let e = load(&t);
    assert!(
        e.contains("<joint name=\"j3\">") && e.contains("loop"),
        "{e}"
    );
    // A cycle with no root at all.
    let t = format!(
        "<robot name=\"r\">{}{}{}{}</robot>",
        link("a"),
        link("b"),
        joint("j1", "revolute", "a", "b"),
        joint("j2", "revolute", "b", "a"),
    );
    let e = load(&t);
    assert!(e.contains("loop"), "{e}");
}

#[test]
fn no_movable_joint_is_refused() {
    let t = format!(
        "<robot name=\"r\">{}{}{}</robot>",
        link("a"),
        link("b"),
        joint("j1", "fixed", "a", "b"),
    );
    let e = load(&t);
    assert!(
        e.contains("no movable joint") && e.contains("'a'") && e.contains("'b'"),
        "{e}"
    );
}

#[test]
fn unknown_tip_is_refused_listing_the_links() {
    let t = format!(
        "<robot name=\"r\">{}{}{}</robot>",
        link("a"),
        link("b"),
        joint("j1", "revolute", "a", "b"),
    );
    let e = Robot::from_urdf_str(
        &t,
        "test.urdf",
        &Options {
            tip: Some("hand".into()),
            ..Options::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert_eq!(e, "test.urdf: tip link 'hand' does not exist (links: a, b)");
}

#[test]
fn unknown_link_reference_names_the_joint() {
    let t = format!(
        "<robot name=\"r\">{}{}</robot>",
        link("a"),
        joint("j1", "revolute", "a", "ghost"),
    );
    let e = load(&t);
    assert_eq!(
        e,
        "test.urdf: <joint name=\"j1\">: <child link=\"ghost\"> names no <link> of this URDF"
    );
}

fn serial(n: usize) -> String {
    let mut t = String::from("<robot name=\"long\">");
    for i in 0..=n {
        t += &link(&format!("l{i}"));
    }
    for i in 0..n {
        t += &joint(
            &format!("j{i}"),
            "revolute",
            &format!("l{i}"),
            &format!("l{}", i + 1),
        );
    }
    t + "</robot>"
}

#[test]
fn more_joints_than_the_maximum_are_refused() {
    let n = MAX_JOINTS + 1;
    assert_eq!(
        load(&serial(n)),
        format!(
            "test.urdf: the chain to 'l{n}' has {n} movable joints; at most {MAX_JOINTS} are \
             supported"
        )
    );
    let r = Robot::from_urdf_str(&serial(MAX_JOINTS), "test.urdf", &Options::default()).unwrap();
    assert_eq!(r.dof(), MAX_JOINTS);
}

#[test]
fn a_massless_chain_end_is_refused() {
    let t = format!(
        "<robot name=\"r\">{}<link name=\"b\"/>{}</robot>",
        link("a"),
        joint("j1", "revolute", "a", "b"),
    );
    let e = load(&t);
    assert!(e.contains("singular at joint 'j1'"), "{e}");
}

#[test]
fn a_planar_joint_on_the_chain_is_refused() {
    let t = format!(
        "<robot name=\"r\">{}{}{}{}{}</robot>",
        link("a"),
        link("b"),
        link("c"),
        joint("j1", "revolute", "a", "b"),
        joint("j2", "planar", "b", "c"),
    );
    let e = Robot::from_urdf_str(
        &t,
        "test.urdf",
        &Options {
            tip: Some("c".into()),
            ..Options::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("<joint name=\"j2\">") && e.contains("planar"),
        "{e}"
    );
}
