use super::*;
use controller::Trajectory;
use fdi::methods::Method;
use node::cli::Clock;

#[test]
fn embedded_default_is_the_paper_scenario() {
    let c = Config::embedded();
    let s = c.scenario();
    assert_eq!(s.trajectory, Trajectory::eq10());
    assert_eq!(s.faults.len(), 1);
    assert_eq!((s.faults[0].joint, s.faults[0].alpha), (1, 0.5));
    assert_eq!(c.run.duration, 48.0);
    assert!(c.fdi.variants.contains_key("manfis") && c.fdi.variants.contains_key("observer"));
    assert_eq!(c.fdi.active, "manfis");
}

#[test]
fn embedded_default_toml_is_the_default_in_code() {
    // Without the merge: every key of the code's default must be written in the file.
    let text: Config = toml::from_str(DEFAULT_TOML).unwrap();
    assert_eq!(text, Config::default());
    assert_eq!(Config::embedded(), Config::default());
}

#[test]
fn the_plant_section_defaults_to_the_plant_binarys_defaults() {
    let p = PlantCfg::default();
    let sim = plant::PlantConfig::default();
    assert_eq!(p.q0, sim.q0);
    assert_eq!(p.uncertainty, sim.uncertainty_bound);
    assert_eq!(p.substeps, sim.substeps);
    assert_eq!(p.hold_ticks, sim.safety.hold_ticks);
    assert_eq!(Config::default().run.seed, sim.uncertainty_seed);
}

#[test]
fn user_file_overrides_key_by_key() {
    let c = Config::from_toml_str("[run]\nduration = 5.0\nclock = \"lockstep\"", "t").unwrap();
    assert_eq!(c.run.duration, 5.0);
    assert_eq!(c.run.clock, Clock::Lockstep);
    assert_eq!(c.run.seed, 1); // untouched default
}

#[test]
fn adding_a_variant_keeps_the_built_in_ones() {
    let c = Config::from_toml_str(
        "[fdi.variants.mine]\ncommand = [\"/opt/my_fdi\", \"--x\"]\n",
        "t",
    )
    .unwrap();
    let names: Vec<_> = c.fdi.variants.keys().map(String::as_str).collect();
    assert_eq!(names, ["manfis", "mine", "observer"]);
    assert_eq!(c.fdi.active, "manfis");
    assert_eq!(c.fdi.variants["manfis"].method, Some(Method::Manfis));
}

#[test]
fn a_named_variant_replaces_the_built_in_one_and_disabled_removes_it() {
    // A command for the name `manfis` replaces the built-in method instead of mixing with it.
    let c = Config::from_toml_str(
        "[fdi]\nactive = \"observer\"\n[fdi.variants.manfis]\ncommand = [\"/opt/x\"]\n",
        "t",
    )
    .unwrap();
    assert_eq!(c.fdi.variants["manfis"].method, None);
    assert_eq!(
        c.fdi.variants["manfis"].command,
        Some(vec!["/opt/x".into()])
    );
    let c = Config::from_toml_str("[fdi.variants.observer]\ndisabled = true\n", "t").unwrap();
    assert_eq!(c.variant_names(), "manfis");
    // A swap to a removed variant is an error.
    let e = Config::from_toml_str(
        "[fdi.variants.observer]\ndisabled = true\n[scenario]\nswaps = [{ time = 1.0, to = \"observer\" }]\n",
        "t",
    )
    .unwrap_err();
    assert!(e.to_string().contains("'observer', not among"), "{e}");
}

#[test]
fn manfis_paper_can_be_a_variant() {
    let c = Config::from_toml_str(
        "[fdi]\nactive = \"paper\"\n[fdi.variants.paper]\nmethod = \"manfis-paper\"\n",
        "t",
    )
    .unwrap();
    assert_eq!(c.fdi.variants["paper"].method, Some(Method::ManfisPaper));
}

#[test]
fn bad_enum_values_name_the_key_and_the_allowed_values() {
    for (text, key, allowed) in [
        ("[run]\nclock = \"sometimes\"", "run.clock", "`realtime`"),
        ("[run]\nftc = \"magic\"", "run.ftc", "`gs-sudden`"),
        ("[controller]\ngains = \"stiff\"", "controller.gains", "`paper-literal`"),
        (
            "[fdi.variants.x]\nmethod = \"anfis\"",
            "fdi.variants.x.method",
            "`manfis-paper`",
        ),
        (
            "[restart.fdi]\npolicy = \"always\"",
            "restart.fdi.policy",
            "`on-failure`",
        ),
        (
            "[scenario]\nprocess_faults = [{ time = 1.0, target = \"supervisor\", kind = \"kill\" }]",
            "scenario.process_faults",
            "`controller`",
        ),
        (
            "[scenario]\nprocess_faults = [{ time = 1.0, target = \"fdi\", kind = \"pause\" }]",
            "scenario.process_faults",
            "`stop`",
        ),
        (
            "[scenario]\ntrajectory = \"cos:0.8:0.5:0,square:1:1:0\"",
            "scenario.trajectory",
            "sin or cos",
        ),
    ] {
        let m = Config::from_toml_str(text, "my.toml").unwrap_err().to_string();
        assert!(
            m.starts_with(&format!("config my.toml: {key}")) && m.contains(allowed),
            "{text}: {m}"
        );
    }
}

#[test]
fn unknown_keys_and_bad_values_name_the_problem() {
    let e = Config::from_toml_str("[run]\ndurration = 5.0", "my.toml").unwrap_err();
    let m = e.to_string();
    assert!(m.contains("my.toml") && m.contains("durration"), "{m}");
    let e = Config::from_toml_str("[bogus]\nx = 1", "t").unwrap_err();
    assert!(e.to_string().contains("bogus"));
    let e = Config::from_toml_str("[run]\nduration = -3.0", "t").unwrap_err();
    assert!(e.to_string().contains("duration"), "{e}");
    let e = Config::from_toml_str("[run]\nftc = \"magic\"", "t").unwrap_err();
    assert!(e.to_string().contains("magic"));
    let e = Config::from_toml_str("[fdi]\nactive = \"nope\"", "t").unwrap_err();
    assert!(e.to_string().contains("nope"));
    let e = Config::from_toml_str("[pinning]\nplant = 99", "t").unwrap_err();
    assert!(e.to_string().contains("pinning.plant"));
    let e = Config::from_toml_str("[run\nduration=1", "t").unwrap_err();
    assert!(e.to_string().contains("t:"));
}

#[test]
fn plant_ranges_are_checked_once_with_the_key() {
    let e = Config::from_toml_str("[plant]\nuncertainty = 0.7", "t").unwrap_err();
    assert_eq!(
        e.to_string(),
        "config t: plant.uncertainty 0.7 is outside [0, 0.5]"
    );
    let e = Config::from_toml_str("[plant]\nsubsteps = 0", "t").unwrap_err();
    assert!(
        e.to_string()
            .contains("plant.substeps 0 is outside 1..=1000"),
        "{e}"
    );
    let e = Config::from_toml_str("[plant]\nbudget_us = 10000", "t").unwrap_err();
    assert!(e.to_string().contains("plant.budget_us 10000"), "{e}");
}

#[test]
fn a_restart_policy_takes_the_documented_default_for_each_key_left_out() {
    let c = Config::from_toml_str("[restart.fdi]\npolicy = \"never\"", "t").unwrap();
    assert_eq!(
        (
            c.restart.fdi.policy,
            c.restart.fdi.max,
            c.restart.fdi.backoff_ms
        ),
        (RestartMode::Never, 50, 20)
    );
    let c = Config::from_toml_str("[restart.plant]\nmax = 3", "t").unwrap();
    assert_eq!(c.restart.plant.policy, RestartMode::OnFailure);
    assert_eq!(c.restart.controller, RestartPolicy::default());
    let e = Config::from_toml_str("[restart.fdi]\npolicy = \"always\"", "t").unwrap_err();
    assert!(e.to_string().contains("restart.fdi.policy"), "{e}");
    assert!(e.to_string().contains("always"), "{e}");
}

#[test]
fn a_run_guard_table_turns_the_monitor_on_with_the_drives_limit_and_bad_keys_are_named() {
    assert_eq!(Config::embedded().ftc_config().guard, None);
    let c = Config::from_toml_str(
        "[run.guard]\nalpha_min = 0.1\n[plant]\nprofile = \"realistic\"",
        "t",
    )
    .unwrap();
    let g = c.ftc_config().guard.expect("guard on");
    assert_eq!(g.alpha_min, 0.1);
    // Unless configured, the monitor plans within the realistic drive's 87 N·m.
    assert_eq!(g.torque_limit, [87.0; 2]);
    let e = Config::from_toml_str("[run.guard]\nalpha_minn = 0.1", "t").unwrap_err();
    assert!(e.to_string().contains("alpha_minn"), "{e}");
    let e = Config::from_toml_str("[run.guard]\nalpha_min = 2.0", "t").unwrap_err();
    assert!(e.to_string().contains("run.guard.alpha_min"), "{e}");
}

#[test]
fn a_lying_variant_takes_a_known_lie_for_the_shipped_fdi_only() {
    let base = "[fdi.variants.liar]\nmethod = \"cusum\"\n";
    let c = Config::from_toml_str(&format!("{base}lie = \"flip:1.5\""), "t").unwrap();
    assert_eq!(c.fdi.variants["liar"].lie.as_deref(), Some("flip:1.5"));
    let e = Config::from_toml_str(&format!("{base}lie = \"sometimes\""), "t").unwrap_err();
    assert!(
        e.to_string()
            .starts_with("config t: fdi.variants.liar.lie: unknown lie 'sometimes' (wrong-joint,"),
        "{e}"
    );
    let e = Config::from_toml_str(
        "[fdi.variants.liar]\ncommand = [\"my-fdi\"]\nlie = \"flip\"",
        "t",
    )
    .unwrap_err();
    assert!(
        e.to_string()
            .contains("fdi.variants.liar.lie is for the shipped fdi"),
        "{e}"
    );
}
