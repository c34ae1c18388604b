//! The committed model file: decoding, damage detection, and (ignored: minutes) reproduction
//! and the full protocol's bars.

use fdi::model_file::{ModelFile, ModelFileError, FORMAT_VERSION};
use fdi_lab::protocol::DEFAULT_SEED;

fn committed() -> Vec<u8> {
    fdi::methods::DEFAULT_MODEL.to_vec()
}

#[test]
fn the_committed_model_decodes_and_round_trips() {
    let bytes = committed();
    let m = ModelFile::from_bytes(&bytes, "default.fdim").unwrap();
    assert_eq!(m.meta.seed, DEFAULT_SEED);
    assert!(
        m.meta.protocol.contains("train 0-75, calibrate 26-105"),
        "{}",
        m.meta.protocol
    );
    assert_eq!(
        m.to_bytes().unwrap(),
        bytes,
        "re-encoding changes the bytes"
    );
}

#[test]
fn a_flipped_byte_is_a_checksum_error() {
    let mut bytes = committed();
    let i = bytes.len() / 2;
    bytes[i] ^= 0x01;
    let e = ModelFile::from_bytes(&bytes, "m.fdim").unwrap_err();
    assert!(matches!(e, ModelFileError::Checksum { .. }), "{e}");
    assert!(e.to_string().contains("corrupt"), "{e}");
}

#[test]
fn a_truncated_file_says_so() {
    let bytes = committed();
    for n in [bytes.len() - 1, 100, 12] {
        let e = ModelFile::from_bytes(&bytes[..n], "m.fdim").unwrap_err();
        assert!(matches!(e, ModelFileError::Truncated { .. }), "{n}: {e}");
        assert!(e.to_string().contains("truncated"), "{e}");
    }
}

#[test]
fn another_format_version_is_refused_by_number() {
    let mut bytes = committed();
    bytes[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    let e = ModelFile::from_bytes(&bytes, "m.fdim").unwrap_err();
    match e {
        ModelFileError::Version {
            found, expected, ..
        } => {
            assert_eq!((found, expected), (FORMAT_VERSION + 1, FORMAT_VERSION))
        }
        e => panic!("{e}"),
    }
}

#[test]
fn random_bytes_are_not_a_model() {
    let mut state = 0x1234_5678_9abc_def0u64;
    let junk: Vec<u8> = (0..4096)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state as u8
        })
        .collect();
    let e = ModelFile::from_bytes(&junk, "junk").unwrap_err();
    assert!(matches!(e, ModelFileError::BadMagic(_)), "{e}");
    assert!(matches!(
        ModelFile::from_bytes(&[], "empty"),
        Err(ModelFileError::BadMagic(_))
    ));
}

#[test]
fn a_missing_file_is_an_io_error_naming_it() {
    let e = ModelFile::load(std::path::Path::new("/nonexistent/m.fdim")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/m.fdim"), "{e}");
}

/// `fdi train` from the default seed reproduces the committed file bit for bit. About half a
/// minute on two cores.
#[test]
#[ignore]
fn retraining_from_the_default_seed_reproduces_the_committed_file() {
    let cfg =
        fdi_lab::training::TrainConfig::standard(DEFAULT_SEED, &fdi_lab::protocol::DEFAULT_ALPHAS);
    let t = fdi_lab::training::train(&cfg).unwrap();
    assert!(
        t.file.to_bytes().unwrap() == committed(),
        "retrained model differs"
    );
}

/// `fdi train --paper-literal` with `arm_at` (s), then `fdi eval --paper-literal --method
/// manfis-paper --ftc none`: the model and the method's summary. The cusum method is not part of
/// the row: its fit is cut to a few runs, which leaves M-ANFIS untouched and keeps each check at
/// about 30 s on two cores.
fn paper_literal_row(arm_at: f64) -> (ModelFile, fdi_lab::eval::MethodSummary) {
    use fdi_lab::eval::{check_paper_literal_model, evaluate, EvalConfig, Method};
    use fdi_lab::training::{train, TrainConfig};
    let mut cfg = TrainConfig::paper_literal(DEFAULT_SEED, &fdi_lab::protocol::DEFAULT_ALPHAS);
    cfg.arm_after_s = arm_at;
    cfg.cusum = fdi_lab::cusum_fit::CusumFitConfig {
        train_runs: 3,
        calibrate_runs: 12,
        ..cfg.cusum
    };
    let model = train(&cfg).unwrap().file;
    check_paper_literal_model(&model).unwrap();
    let mut e = EvalConfig::standard(DEFAULT_SEED, &fdi_lab::protocol::DEFAULT_ALPHAS);
    e.methods = vec![Method::ManfisPaper];
    e.rules = vec![];
    e.gains = controller::Gains::paper_literal();
    e.min_amplitude = 0.0;
    let r = evaluate(&e, &model, "paper-literal");
    eprintln!("{}", fdi_lab::eval::render(&r));
    let m = r.methods[0].clone();
    assert_eq!((m.cases, m.healthy_runs), (240, 40));
    (model, m)
}

/// Training and evaluation are deterministic, so every count is pinned exactly: a tolerance of
/// even one case would let "0 false alarms" pass with one.
fn near(what: &str, got: usize, want: usize) {
    assert_eq!(got, want, "{what}: {got}, documented {want}");
}

/// The like-for-like paper row (docs/FDI.md, "The like-for-like paper row"; README), armed
/// from the first tick as the text reads. Documented: 37 of 240 isolated (15.42 %), 1 wrong
/// joint, 43 detected, no false alarm in the 40 healthy runs and none before the fault, mean
/// detection delay 9.90 s (bound ±0.5 s).
#[test]
#[ignore]
fn the_paper_literal_row_holds() {
    let (model, m) = paper_literal_row(0.0);
    // The raw-target estimators without normalization are not degenerate: on the 30 held-out
    // calibration runs they beat the Euler predictor 2.6–2.9× (documented held-out RMSE q1
    // 8.789e-6, q2 1.103e-5, q̇1 1.736e-3, q̇2 2.202e-3; within 1 %, the file is deterministic).
    for (name, want) in [
        ("q1", 8.789e-6),
        ("q2", 1.103e-5),
        ("qd1", 1.736e-3),
        ("qd2", 2.202e-3),
    ] {
        let k = |key: &str| model.meta.metrics[&format!("estimator.{name}.{key}")];
        let got = k("heldout_rmse");
        assert!((got - want).abs() <= 0.01 * want, "{name}: {got} vs {want}");
        assert!(got < k("heldout_euler_rmse") / 2.0, "{name}");
    }
    near("isolated", m.isolated_cases, 37);
    near("detected", m.detected_cases, 43);
    near("wrong joint", m.wrong_joint_cases, 1);
    near("false alarms", m.false_alarms, 0);
    near("alarms before the fault", m.early_alarms, 0);
    assert!(
        (m.detection_delay_s.mean - 9.90).abs() <= 0.5,
        "detection delay {:?}",
        m.detection_delay_s
    );
    // Far below the paper's 87.083 %: the literal reading is not the paper's result.
    assert!(m.isolation_pct < 87.083);
}

/// The nearest sensible alternative (docs/FDI.md): everything literal but the start transient,
/// which neither calibrates the bands nor is checked (armed at 3 s, as the shipped model).
/// Documented: 173 of 240 isolated (72.08 %), 8 wrong joint, 174 detected, each in one tick but
/// one (mean 0.012 s, bound 0.02 s), 11 of 40 healthy runs alarming, 66 faulty runs alarming
/// before the fault.
#[test]
#[ignore]
fn the_paper_literal_row_armed_at_3_s_holds() {
    let (_, m) = paper_literal_row(3.0);
    near("isolated", m.isolated_cases, 173);
    near("detected", m.detected_cases, 174);
    near("wrong joint", m.wrong_joint_cases, 8);
    near("false alarms", m.false_alarms, 11);
    near("alarms before the fault", m.early_alarms, 66);
    assert!(
        m.detection_delay_s.mean <= 0.02,
        "{:?}",
        m.detection_delay_s
    );
}

/// `fdi/models/realistic.fdim`, written by `fdi train --profile realistic`.
const REALISTIC: &[u8] = include_bytes!("../../fdi/models/realistic.fdim");

#[test]
fn the_committed_realistic_model_decodes_and_says_how_it_was_trained() {
    let m = ModelFile::from_bytes(REALISTIC, "realistic.fdim").unwrap();
    assert_eq!(m.meta.seed, fdi_lab::protocol_v2::DEFAULT_SEED);
    assert!(
        m.meta
            .protocol
            .starts_with("protocol v2, profile realistic, seed 271828")
            && m.meta.protocol.ends_with("test split unused"),
        "{}",
        m.meta.protocol
    );
    assert!(m.meta.created_by.contains("train --profile realistic"));
    assert_eq!(m.to_bytes().unwrap(), REALISTIC);
    // Bands from the realistic calibrate split: far wider than the ideal plant's (its r_q band
    // is of order 0.1 mrad, the realistic encoder noise alone 0.05 mrad per reading).
    let ideal = ModelFile::from_bytes(&committed(), "default").unwrap();
    let w = |m: &ModelFile| m.manfis.thresholds.r_q_dot[0].1 - m.manfis.thresholds.r_q_dot[0].0;
    assert!(w(&m) > 10.0 * w(&ideal), "{} vs {}", w(&m), w(&ideal));
    // The training figures docs/FDI.md quotes ("Retrained on the realistic plant"), within
    // 0.2 % (half a unit of the third printed digit): the file itself is reproduced bit for bit
    // by the slow check below, so these only guard the documented rounding.
    let k = |key: &str| m.meta.metrics[key];
    let close = |key: &str, want: f64| {
        let v = k(key);
        assert!(
            (v - want).abs() <= 2e-3 * want.abs(),
            "{key}: {v} vs documented {want}"
        );
    };
    close("detect_margin", 0.374);
    close("validate.detect_margin_needed", 0.249);
    close("observer_margin", 0.455);
    close("validate.observer_margin_needed", 0.303);
    for (name, anfis, linear) in [
        ("estimator.q1.heldout", 1.420e-4, 2.021e-4),
        ("estimator.q2.heldout", 1.844e-4, 2.230e-4),
        ("estimator.qd1.heldout", 1.809e-2, 2.154e-2),
        ("estimator.qd2.heldout", 2.094e-2, 2.359e-2),
        ("approximator.manfis.f1.check", 1.677, 3.158),
        ("approximator.manfis.f2.check", 0.787, 1.816),
        ("approximator.manfis-paper.f1.check", 4.134, 3.223),
        ("approximator.manfis-paper.f2.check", 1.582, 1.820),
    ] {
        close(&format!("{name}_rmse"), anfis);
        close(&format!("{name}_linear_rmse"), linear);
    }
    for key in ["estimator.q1.epoch", "approximator.manfis-paper.f1.epoch"] {
        assert_eq!(k(key), 20.0, "{key}");
    }
    assert_eq!(m.meta.data_rows["estimator.q1"], 75_200);
    assert_eq!(m.meta.data_rows["on_threshold_runs"], 33);
    assert_eq!(m.meta.data_rows["on_threshold_runs_lost"], 15);
    // The cusum method's residual model (docs/FDI.md, "The CUSUM method"): the momentum
    // residual's RMS on the train split before and after it, 3.74 → 1.71 N·m on joint 1 and
    // 1.21 → 0.689 N·m on joint 2, within the same 0.2 %.
    close("cusum.j1.raw_rms", 3.742);
    close("cusum.j1.corrected_rms", 1.707);
    close("cusum.j2.raw_rms", 1.211);
    close("cusum.j2.corrected_rms", 0.689);
    assert_eq!(m.meta.data_rows["cusum.calibrate_runs"], 375);
}

/// `fdi train --profile realistic` from the default v2 seed reproduces the committed
/// `realistic.fdim` bit for bit. 160–184 s measured on the shared two cores at a load average of 10.
#[test]
#[ignore]
fn retraining_on_the_realistic_plant_reproduces_the_committed_file() {
    let cfg = fdi_lab::training::TrainConfig::v2(fdi_lab::protocol_v2::DEFAULT_SEED, "realistic");
    let t = fdi_lab::training::train(&cfg).unwrap();
    assert!(
        t.file.to_bytes().unwrap() == REALISTIC,
        "retrained realistic model differs"
    );
}

/// The documented figures of the full protocol (docs/FDI.md, docs/FTC.md, README "Results in
/// brief" and its FTC table; `docs/results/eval-seed2024.txt`): 240 faulty + 40 healthy test runs
/// per method, every FTC rule, default seed. This is `fdi eval --method all --ftc all` (3 000
/// closed-loop runs, 34.5 s on two idle cores). The run is deterministic: counts are pinned
/// exactly, and each other bound is derived from the documented value.
#[test]
#[ignore]
fn the_full_protocol_meets_the_bars() {
    use fdi_lab::eval::{EvalConfig, Method, MethodSummary};
    let model = ModelFile::from_bytes(&committed(), "default").unwrap();
    let mut cfg = EvalConfig::standard(DEFAULT_SEED, &fdi_lab::protocol::DEFAULT_ALPHAS);
    cfg.methods = Method::ALL.to_vec();
    cfg.rules = ftc::FtcRule::ALL.to_vec();
    let r = fdi_lab::eval::evaluate(&cfg, &model, "default");
    eprintln!("{}", fdi_lab::eval::render(&r));
    let by = |n: &str| -> &MethodSummary { r.methods.iter().find(|m| m.method == n).unwrap() };
    // (method, isolated cases documented, mean isolation delay documented (s), bound (s)).
    // Isolation, exact (a deterministic count: "100 %" must not pass at 239): manfis 240/240,
    // manfis-paper 239/240 (99.58 %), observer 240/240. Isolation delay: manfis 4.16 s (never
    // below the paper's 3.2 s + the 0.8 s filter), manfis-paper 4.28 s, observer 0.32 s; bound
    // +10 % (the filters fix most of it; a slower isolation means the model's separation shrank).
    for (name, iso_doc, delay_doc, delay_max) in [
        ("manfis", 240, 4.16, 4.6),
        ("manfis-paper", 239, 4.28, 4.7),
        ("observer", 240, 0.32, 0.36),
    ] {
        let m = by(name);
        assert_eq!((m.cases, m.healthy_runs), (240, 40), "{name}");
        assert_eq!(
            m.isolated_cases, iso_doc,
            "{name}: isolated {}/240, documented {iso_doc}/240",
            m.isolated_cases
        );
        assert!(
            m.isolation_delay_s.mean <= delay_max,
            "{name}: isolation delay {:.3} s, documented {delay_doc} s",
            m.isolation_delay_s.mean
        );
        // Documented 0 / 40 false alarms and none before the fault in a faulty run: exact, no
        // margin (one false alarm would make the README's "0 false alarms" wrong).
        assert_eq!(m.false_alarms, 0, "{name}: false alarms");
        assert_eq!(m.early_alarms, 0, "{name}: alarms before the fault");
        // Documented: every fault detected, delay 0.010 / 0.010 s (mean / max: one tick in every
        // case). Bound: all 240 detected; max ≤ 0.02 s (one tick of margin), mean ≤ 0.0105 s
        // (at most 12 of 240 cases a tick late).
        assert_eq!(m.detected_cases, 240, "{name}: detected");
        assert!(
            m.detection_delay_s.max <= 0.02 + 1e-9 && m.detection_delay_s.mean <= 0.0105,
            "{name}: detection delay {:?}",
            m.detection_delay_s
        );
        // Documented mean |α̂ − α| 0.006 / 0.011 / 0.009; bound 0.015 (+36 % of the largest).
        assert!(
            m.alpha_abs_err_mean <= 0.015,
            "{name}: |α̂ − α| {}",
            m.alpha_abs_err_mean
        );
    }
    // The paper's 87.083 % is beaten by every method, as the README says.
    assert!(by("manfis-paper").isolation_pct > 87.083);

    // README's FTC table and docs/FTC.md (manfis in the loop): RMS mean over the 240 cases,
    // documented none 9.84e-2, gs-sudden 3.36e-1, gs 3.36e-1, comp 5.73e-2, bound ±3 %; cases
    // better than none documented gs-sudden 161, gs 161, comp 240 (all 240: the reason comp
    // is the default), exact.
    let manfis = &by("manfis").tracking_rms_after_fault_rad;
    for (rule, rms_doc, beats_doc) in [
        ("none", 9.84e-2, 0),
        ("gs-sudden", 3.36e-1, 161),
        ("gs", 3.36e-1, 161),
        ("comp", 5.73e-2, 240),
    ] {
        let s = &manfis[rule];
        assert_eq!(s.cases, 240);
        assert!(
            (s.rms_mean - rms_doc).abs() <= 0.03 * rms_doc,
            "manfis / {rule}: RMS mean {:.4e}, documented {rms_doc:.3e}",
            s.rms_mean
        );
        assert_eq!(
            s.beats_none, beats_doc,
            "manfis / {rule}: beats none in {}/240, documented {beats_doc}",
            s.beats_none
        );
    }
    // comp / none on average: documented 5.73e-2 / 9.84e-2 = 0.58; bound 0.62 (+7 %, the
    // ±3 % of the two means above compounded).
    assert!(manfis["comp"].rms_mean <= 0.62 * manfis["none"].rms_mean);
    // docs/FTC.md with the observer in the loop: comp 2.82e-2 (240/240), none 9.84e-2: ±3 %.
    let obs = &by("observer").tracking_rms_after_fault_rad;
    assert!(
        (obs["comp"].rms_mean - 2.82e-2).abs() <= 0.03 * 2.82e-2,
        "observer / comp: RMS mean {:.4e}",
        obs["comp"].rms_mean
    );
    assert_eq!(obs["comp"].beats_none, 240);

    // docs/FTC.md "Healthy test runs: RMS 5.1e-4 rad" (5.06e-4 in the eval text): ±5 %.
    assert!(
        (r.healthy_tracking_rms_rad - 5.06e-4).abs() <= 0.05 * 5.06e-4,
        "healthy RMS {:.4e}",
        r.healthy_tracking_rms_rad
    );
}
