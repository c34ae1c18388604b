use super::*;

fn cli() -> Overrides {
    Overrides {
        namespace: "t".into(),
        out: "out/t".into(),
        ..Default::default()
    }
}

fn parse(text: &str) -> anyhow::Result<RobotFile> {
    RobotFile::from_toml_str(text, Path::new("t.toml"))
}

#[test]
fn the_shipped_panda_config_parses_and_validates() {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../docs/configs/panda.toml"
    ));
    let f = RobotFile::load_if_robot(path, false)
        .unwrap()
        .expect("[robot]");
    let a = run_args(Some(&f), &cli()).unwrap();
    assert_eq!(a.lp.model.robot.as_deref(), Some("panda"));
    assert_eq!((a.lp.rate, a.lp.duration, a.lp.seed), (1000.0, 12.0, 1));
    assert_eq!(a.lp.faults, ["4:0.5@5.0"]);
    assert_eq!(
        (a.fdi.as_deref(), a.comp, a.guard),
        (Some("observer"), true, false)
    );
    assert_eq!(a.clock, Clock::Realtime);
    // The two-joint loader refuses it by its section, not as an unknown key.
    let e = crate::config::Config::load(path).unwrap_err().to_string();
    assert!(e.contains("[robot] selects the n-joint"), "{e}");
}

#[test]
fn the_command_line_wins_over_the_file() {
    let f = parse(
        "[robot]\nname = \"panda\"\n[run]\nduration = 10.0\nrate_hz = 500\nseed = 3\n\
         [scenario]\nfaults = [{ time = 5.0, joint = 4, alpha = 0.5 }]\n",
    )
    .unwrap();
    let a = run_args(Some(&f), &cli()).unwrap();
    assert_eq!((a.lp.duration, a.lp.rate, a.lp.seed), (10.0, 500.0, 3));
    let o = Overrides {
        robot: Some("ur5".into()),
        duration: Some(2.0),
        rate: Some(250.0),
        faults: vec!["2:0.3@1".into()],
        ftc: Some(FtcRule::None),
        ..cli()
    };
    let a = run_args(Some(&f), &o).unwrap();
    assert_eq!(a.lp.model.robot.as_deref(), Some("ur5"));
    assert_eq!((a.lp.duration, a.lp.rate, a.lp.seed), (2.0, 250.0, 3));
    assert_eq!(a.lp.faults, ["2:0.3@1"]);
    assert_eq!((a.fdi, a.comp), (None, false));
}

#[test]
fn a_relative_urdf_is_relative_to_the_file_and_a_payload_table_is_kg_at_t() {
    let f = RobotFile::from_toml_str(
        "[robot]\nurdf = \"arm.urdf\"\npayload = { kg = 0.6, time = 5.0 }\n",
        Path::new("some/dir/c.toml"),
    )
    .unwrap();
    let sec = f.robot.clone().unwrap();
    let m = model_args(&f, &sec, None).unwrap();
    assert_eq!(m.urdf, Some(PathBuf::from("some/dir/arm.urdf")));
    assert_eq!(
        payload_arg(sec.payload.as_ref().unwrap()).unwrap(),
        "0.6@5.0"
    );
}

#[test]
fn unknown_and_two_joint_keys_are_refused_by_name() {
    for (text, want) in [
        ("[robot]\nname = \"panda\"\ncolour = 1\n", "robot: unknown field `colour`"),
        ("[robot]\nname = \"panda\"\n[run]\nspeed = 1\n", "run: unknown field `speed`"),
        ("[robot]\nname = \"panda\"\n[plant]\nprofile = \"realistic\"\n", "plant.profile is a setting of the paper's two-joint stack"),
        ("[robot]\nname = \"panda\"\n[scenario]\nswaps = []\n", "scenario.swaps is a setting"),
        ("[robot]\nname = \"panda\"\n[controller]\ngains = \"damped\"\n", "controller is a setting"),
        (
            "[robot]\nname = \"panda\"\n[scenario]\nfaults = [{ time = 1.0, joint = 1, alpha = 0.5, family = \"incipient\" }]\n",
            "scenario.faults[0].family is a setting",
        ),
    ] {
        let e = format!("{:#}", parse(text).unwrap_err());
        assert!(e.contains(want) && e.contains("t.toml"), "{text}: {e}");
    }
    // `family = "abrupt"` is the n-joint plant's only kind: accepted.
    let f = parse(
        "[robot]\nname = \"panda\"\n[scenario]\nfaults = [{ time = 1.0, joint = 1, alpha = 0.5, family = \"abrupt\" }]\n",
    )
    .unwrap();
    assert_eq!(run_args(Some(&f), &cli()).unwrap().lp.faults, ["1:0.5@1.0"]);
}
