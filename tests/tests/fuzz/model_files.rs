//! Model files under fuzzing: mutations of the shipped model whose frame and CRC are
//! recomputed, so that the bincode decoder and `validate()` see the hostile payload; an accepted
//! mutant must satisfy the documented model invariants (restated here, section by section) and
//! run through every diagnoser without a panic; single parameters set to edge values are
//! checked against the validation rules one by one.

use super::*;

pub(super) const HEADER_LEN: usize = 24;

fn default_model() -> ModelFile {
    ModelFile::from_bytes(fdi::methods::DEFAULT_MODEL, "default").expect("the shipped model loads")
}

/// `header` (magic and format version of a good file) around `payload`, with the payload's
/// length and CRC-32 recomputed as `ModelFile::to_bytes` writes them.
fn frame(header: &[u8], payload: &[u8]) -> Vec<u8> {
    let mut b = header[..12].to_vec();
    b.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    b.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
    b.extend_from_slice(payload);
    b
}

/// A change to a payload; offsets are taken modulo its length.
#[derive(Debug, Clone)]
enum Mutation {
    /// Overwrite bytes from an offset.
    Set(usize, Vec<u8>),
    /// Overwrite eight bytes with a float's (lands on a parameter or splits fields).
    Float(usize, f64),
    /// A length marker of bincode's varint (251: u16, 252: u32, 253: u64 follows) and the
    /// bytes of a large value.
    Length(usize, u8, [u8; 8]),
    Insert(usize, Vec<u8>),
    Remove(usize, usize),
    Truncate(usize),
}

fn special_float() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(-0.0),
        Just(-1.0),
        Just(1e300),
        Just(-1e300),
        Just(f64::MIN_POSITIVE / 2.0),
        any::<f64>(),
    ]
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let at = any::<usize>();
    prop_oneof![
        6 => (at, proptest::collection::vec(any::<u8>(), 1..=4)).prop_map(|(a, b)| Mutation::Set(a, b)),
        4 => (at, special_float()).prop_map(|(a, v)| Mutation::Float(a, v)),
        2 => (at, 251u8..=255, any::<[u8; 8]>()).prop_map(|(a, m, v)| Mutation::Length(a, m, v)),
        1 => (at, proptest::collection::vec(any::<u8>(), 1..=16)).prop_map(|(a, b)| Mutation::Insert(a, b)),
        1 => (at, 1usize..=16).prop_map(|(a, n)| Mutation::Remove(a, n)),
        1 => at.prop_map(Mutation::Truncate),
    ]
}

fn mutate(payload: &[u8], mutations: &[Mutation]) -> Vec<u8> {
    let mut p = payload.to_vec();
    for m in mutations {
        let at = |a: usize| a % p.len().max(1);
        match m {
            Mutation::Set(a, b) => {
                let a = at(*a);
                for (i, x) in b.iter().enumerate() {
                    if let Some(y) = p.get_mut(a + i) {
                        *y = *x;
                    }
                }
            }
            Mutation::Float(a, v) => {
                let a = at(*a);
                let end = (a + 8).min(p.len());
                p[a..end].copy_from_slice(&v.to_le_bytes()[..end - a]);
            }
            Mutation::Length(a, marker, v) => {
                let a = at(*a);
                let mut b = vec![*marker];
                b.extend_from_slice(v);
                p.splice(a..(a + 1).min(p.len()), b);
            }
            Mutation::Insert(a, b) => {
                let a = at(*a);
                p.splice(a..a, b.iter().copied());
            }
            Mutation::Remove(a, n) => {
                let a = at(*a);
                let end = (a + n).min(p.len());
                p.drain(a..end);
            }
            Mutation::Truncate(a) => {
                let a = at(*a);
                p.truncate(a);
            }
        }
    }
    p
}

/// The documented invariants of one ANFIS (`Anfis::validate`): sizes consistent and within
/// 8 inputs × 4 functions, every value finite, every width a > 0, every std > 0.
fn anfis_invariants(m: &Anfis, inputs: usize) -> Result<(), String> {
    let n = m.mfs.len();
    let finite = |v: &[f64]| {
        v.iter()
            .all(|x| f64::NEG_INFINITY < *x && *x < f64::INFINITY)
    };
    if n != inputs || m.normalizer.mean.len() != n || m.normalizer.std.len() != n {
        return Err(format!("{n} inputs"));
    }
    if !finite(&m.normalizer.mean) || !m.normalizer.std.iter().all(|s| finite(&[*s]) && *s > 0.0) {
        return Err("normalizer".into());
    }
    let mut rules = 1;
    for mfs in &m.mfs {
        if !(1..=4).contains(&mfs.len()) {
            return Err(format!("{} functions", mfs.len()));
        }
        if !mfs.iter().all(|f| finite(&[f.a, f.b, f.c]) && f.a > 0.0) {
            return Err("membership function".into());
        }
        rules *= mfs.len();
    }
    if m.consequents.len() != rules * (n + 1) || !finite(&m.consequents) {
        return Err("consequents".into());
    }
    Ok(())
}

/// The invariants a loaded model file guarantees to the diagnosers (what `ModelFile::validate`
/// documents, restated).
fn model_invariants(m: &ModelFile) -> Result<(), String> {
    let ok_band = |b: &(f64, f64)| b.0 < b.1;
    let duration = |v: f64| (0.0..f64::INFINITY).contains(&v);
    let man = &m.manfis;
    if man.estimators.len() != 4 || man.approximators.len() != 2 {
        return Err("counts".into());
    }
    for e in &man.estimators {
        anfis_invariants(&e.anfis, 6).map_err(|x| format!("estimator: {x}"))?;
    }
    for (a, v) in man.approximators.iter().zip(Variant::ALL) {
        if a.variant != v {
            return Err("approximator order".into());
        }
        for f in &a.anfis {
            anfis_invariants(f, 6).map_err(|x| format!("approximator: {x}"))?;
        }
        if !a
            .on_threshold
            .iter()
            .all(|t| *t > 0.0 && *t < f64::INFINITY)
            || !a.domain.iter().flatten().all(|(lo, hi)| lo <= hi)
            || a.guard.is_some_and(|g| !duration(g))
        {
            return Err("approximator thresholds / domain / guard".into());
        }
    }
    let t = &man.thresholds;
    if !t.r_q.iter().chain(&t.r_qd).chain(&t.r_q_dot).all(ok_band) {
        return Err("residual bands".into());
    }
    for v in [
        man.arm_after_s,
        man.activation_delay_s,
        man.continuity_s,
        man.alpha_tau_s,
    ] {
        if !duration(v) {
            return Err(format!("a duration is {v}"));
        }
    }
    let o = &m.observer;
    let r = &o.residuals;
    let gain = o.k_o > 0.0 && o.k_o < f64::INFINITY;
    let bands = r.r_q.iter().chain(&r.r_qd).chain(&r.r_q_dot);
    if !gain || !bands.chain(&o.momentum).all(ok_band) {
        return Err("observer gain / bands".into());
    }
    for v in [o.isolation_window_s, o.alpha_tau_s, o.clear_after_s] {
        if !duration(v) {
            return Err(format!("an observer duration is {v}"));
        }
    }
    cusum_invariants(&m.cusum)
}

/// The `cusum` section's rules (`CusumModel::validate`, restated): a lag gain K_O with
/// 0 < K_O·Δt < 1 (the discrete lag is stable and does not overshoot), finite residual-model
/// coefficients, σ₀ > 0 and σ₁ ≥ 0 finite (a positive variance), design losses strictly
/// between 0 and 1, thresholds positive (h = +∞ is allowed: the uncalibrated model never alarms;
/// NaN is not), a finite positive clearing threshold and a finite non-negative arming time.
fn cusum_invariants(c: &fdi::cusum::CusumModel) -> Result<(), String> {
    if !(finite(c.k_o) && c.k_o > 0.0 && c.k_o * DT < 1.0) {
        return Err(format!("cusum gain {}", c.k_o));
    }
    if !c.beta.iter().flatten().all(|b| finite(*b)) {
        return Err("cusum coefficient".into());
    }
    if !c
        .sigma
        .iter()
        .all(|[s0, s1]| finite(*s0) && *s0 > 0.0 && finite(*s1) && *s1 >= 0.0)
    {
        return Err("cusum σ".into());
    }
    if !c.bank.iter().all(|a| 0.0 < *a && *a < 1.0) {
        return Err("cusum bank".into());
    }
    if !(c.h.iter().all(|h| *h > 0.0) && finite(c.h_clear) && c.h_clear > 0.0) {
        return Err("cusum thresholds".into());
    }
    if !(finite(c.arm_after_s) && c.arm_after_s >= 0.0) {
        return Err(format!("cusum arm_after_s {}", c.arm_after_s));
    }
    Ok(())
}

/// How far a model took its diagnosers.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
struct Reached {
    alarm: bool,
    observer_alarm: bool,
    /// The M-ANFIS approximators ran (a raw output other than 0).
    approximators: bool,
}

/// Runs every diagnoser a model file feeds over a smooth trajectory that the nominal dynamics do
/// not explain, long enough to pass the alarm's arming and the approximators' activation delay
/// by a second (at most 20 s): a model the file accepted must not make one panic, and an
/// M-ANFIS output marked valid must be finite.
fn exercise(m: &ModelFile) -> Result<Reached, TestCaseError> {
    let mut manfis = [
        ManfisDiagnoser::new(&m.manfis, Variant::Best, 0),
        ManfisDiagnoser::new(&m.manfis, Variant::Paper, 0),
    ];
    let mut observer = Observer::new(m.observer, 0);
    let mut cusum = fdi::cusum::CusumDiagnoser::new(m.cusum, 0);
    let mut torque = TorqueSample::default();
    let mut reached = Reached::default();
    let stages = m.manfis.arm_after_s + m.manfis.activation_delay_s + 1.0;
    let ticks = (stages / DT).min(2_000.0) as u64;
    for k in 0..ticks {
        let t = k as f64 * DT;
        let s = StateSample {
            header: Header::new(k, 0),
            t,
            q: [0.1 + 0.5 * t.sin(), -0.3 * (2.0 * t).cos()],
            qd: [0.5 * t.cos(), 0.6 * (2.0 * t).sin()],
            ..Default::default()
        };
        for d in &mut manfis {
            let out = d.step(&s, &torque);
            let floats = out.r_q.iter().chain(&out.r_qd).chain(&out.r_q_dot);
            let all_finite = floats
                .chain(&out.f_hat)
                .chain(&out.alpha_hat)
                .all(|v| v.is_finite());
            prop_assert!(out.valid == 0 || all_finite, "valid output {:?}", out);
            reached.alarm |= out.alarm == 1;
            reached.approximators |= d.raw_f.iter().any(|f| *f != 0.0);
        }
        reached.observer_alarm |= observer.step(&s, &torque).alarm == 1;
        let out = cusum.step(&s, &torque);
        let finite = out
            .f_hat
            .iter()
            .chain(&out.alpha_hat)
            .all(|v| v.is_finite());
        prop_assert!(out.valid == 0 || finite, "valid cusum output {:?}", out);
        torque = TorqueSample {
            header: Header::new(k, 0),
            tau: [2.0 * t.sin(), 0.5 + t.cos()],
            ..Default::default()
        };
    }
    Ok(reached)
}

/// The exercise is not idle on the shipped model: every stage runs.
#[test]
fn the_exercise_reaches_every_stage_of_the_shipped_model() {
    let r = exercise(&default_model()).unwrap();
    assert_eq!(
        r,
        Reached {
            alarm: true,
            observer_alarm: true,
            approximators: true
        }
    );
}

#[test]
fn model_file_mutants_with_a_recomputed_crc_reach_the_decoder_and_validation() {
    let good = fdi::methods::DEFAULT_MODEL;
    let payload = &good[HEADER_LEN..];
    let outcomes = RefCell::new(BTreeMap::<&'static str, u64>::new());
    let strategy = proptest::collection::vec(mutation(), 1..=3);
    runner(MODEL_CASES)
        .run(&strategy, |ms| {
            let b = frame(good, &mutate(payload, &ms));
            let kind = match ModelFile::from_bytes(&b, "mutant") {
                Ok(m) => {
                    model_invariants(&m)
                        .map_err(|e| TestCaseError::fail(format!("accepted, but {e}: {ms:?}")))?;
                    if exercise(&m)?.approximators {
                        "accepted, approximators ran"
                    } else {
                        "accepted"
                    }
                }
                Err(ModelFileError::Decode { .. }) => "decode error",
                Err(ModelFileError::Invalid { .. }) => "invalid model",
                Err(e) => {
                    return Err(TestCaseError::fail(format!(
                        "a reframed mutant must reach the decoder, got {e}"
                    )))
                }
            };
            *outcomes.borrow_mut().entry(kind).or_default() += 1;
            Ok(())
        })
        .unwrap();
    let o = outcomes.into_inner();
    eprintln!("model file mutants: {MODEL_CASES} cases, {o:?}");
    for kind in [
        "accepted, approximators ran",
        "decode error",
        "invalid model",
    ] {
        assert!(
            o.get(kind).copied().unwrap_or(0) >= u64::from(MODEL_CASES) / 50,
            "too few '{kind}': {o:?}"
        );
    }
}

#[test]
fn anfis_file_mutants_with_a_recomputed_crc_reach_the_decoder_and_validation() {
    let m = default_model();
    let file = AnfisFile {
        inputs: (1..=6).map(|i| format!("x{i}")).collect(),
        target: "y".into(),
        model: m.manfis.estimators[0].anfis.clone(),
        epochs: 10,
        train_rmse: 1e-3,
        rows: 1000,
    };
    let good = file.to_bytes();
    let payload = &good[HEADER_LEN..];
    let outcomes = RefCell::new(BTreeMap::<&'static str, u64>::new());
    let strategy = proptest::collection::vec(mutation(), 1..=3);
    runner(MODEL_CASES)
        .run(&strategy, |ms| {
            let b = frame(&good, &mutate(payload, &ms));
            let kind = match AnfisFile::from_bytes(&b, "mutant") {
                Ok(f) => {
                    anfis_invariants(&f.model, f.inputs.len())
                        .map_err(|e| TestCaseError::fail(format!("accepted, but {e}: {ms:?}")))?;
                    let x = f.model.normalizer.mean.clone();
                    let _ = f.model.predict(&x);
                    let _ = f.model.try_predict(&x);
                    "accepted"
                }
                Err(AnfisFileError::Decode { .. }) => "decode error",
                Err(AnfisFileError::Invalid { .. }) => "invalid model",
                Err(e) => {
                    return Err(TestCaseError::fail(format!(
                        "a reframed mutant must reach the decoder, got {e}"
                    )))
                }
            };
            *outcomes.borrow_mut().entry(kind).or_default() += 1;
            Ok(())
        })
        .unwrap();
    let o = outcomes.into_inner();
    eprintln!("ANFIS file mutants: {MODEL_CASES} cases, {o:?}");
    for kind in ["accepted", "decode error", "invalid model"] {
        assert!(
            o.get(kind).copied().unwrap_or(0) >= u64::from(MODEL_CASES) / 50,
            "too few '{kind}': {o:?}"
        );
    }
}

/// A rule of `ModelFile::validate`: sets one parameter (chosen by the index) of a valid model to
/// a value and says whether the documented rules accept the result.
type Edit = fn(&mut ModelFile, usize, f64) -> bool;

fn anfis_mut(m: &mut ModelFile, i: usize) -> &mut Anfis {
    let i = i % 8;
    if i < 4 {
        &mut m.manfis.estimators[i].anfis
    } else {
        &mut m.manfis.approximators[(i - 4) / 2].anfis[i % 2]
    }
}

fn finite(v: f64) -> bool {
    f64::NEG_INFINITY < v && v < f64::INFINITY
}

fn band(b: &mut (f64, f64), i: usize, v: f64) -> bool {
    match i % 2 {
        0 => b.0 = v,
        _ => b.1 = v,
    }
    b.0 < b.1
}

fn edits() -> Vec<(&'static str, Edit)> {
    vec![
        ("normalizer mean", |m, i, v| {
            let a = anfis_mut(m, i);
            let n = a.normalizer.mean.len();
            a.normalizer.mean[(i / 8) % n] = v;
            finite(v)
        }),
        ("normalizer std", |m, i, v| {
            let a = anfis_mut(m, i);
            let n = a.normalizer.std.len();
            a.normalizer.std[(i / 8) % n] = v;
            finite(v) && v > 0.0
        }),
        ("MF width a", |m, i, v| {
            let a = anfis_mut(m, i);
            let mfs = &mut a.mfs[(i / 8) % 6];
            let n = mfs.len();
            mfs[(i / 48) % n].a = v;
            finite(v) && v > 0.0
        }),
        ("MF slope b", |m, i, v| {
            let a = anfis_mut(m, i);
            let mfs = &mut a.mfs[(i / 8) % 6];
            let n = mfs.len();
            mfs[(i / 48) % n].b = v;
            finite(v)
        }),
        ("MF centre c", |m, i, v| {
            let a = anfis_mut(m, i);
            let mfs = &mut a.mfs[(i / 8) % 6];
            let n = mfs.len();
            mfs[(i / 48) % n].c = v;
            finite(v)
        }),
        ("consequent", |m, i, v| {
            let a = anfis_mut(m, i);
            let n = a.consequents.len();
            a.consequents[(i / 8) % n] = v;
            finite(v)
        }),
        ("manfis duration", |m, i, v| {
            let man = &mut m.manfis;
            let field = match i % 4 {
                0 => &mut man.arm_after_s,
                1 => &mut man.activation_delay_s,
                2 => &mut man.continuity_s,
                _ => &mut man.alpha_tau_s,
            };
            *field = v;
            finite(v) && v >= 0.0
        }),
        ("on-threshold", |m, i, v| {
            m.manfis.approximators[i % 2].on_threshold[(i / 2) % 2] = v;
            finite(v) && v > 0.0
        }),
        ("guard", |m, i, v| {
            m.manfis.approximators[i % 2].guard = Some(v);
            finite(v) && v >= 0.0
        }),
        ("domain", |m, i, v| {
            let d = &mut m.manfis.approximators[i % 2].domain[(i / 2) % 2][(i / 4) % 6];
            match (i / 24) % 2 {
                0 => d.0 = v,
                _ => d.1 = v,
            }
            d.0 <= d.1
        }),
        ("residual band", |m, i, v| {
            let t = &mut m.manfis.thresholds;
            let b = match i % 3 {
                0 => &mut t.r_q,
                1 => &mut t.r_qd,
                _ => &mut t.r_q_dot,
            };
            band(&mut b[(i / 3) % 2], i / 6, v)
        }),
        ("observer gain", |m, _, v| {
            m.observer.k_o = v;
            finite(v) && v > 0.0
        }),
        ("observer band", |m, i, v| {
            let o = &mut m.observer;
            let r = &mut o.residuals;
            let b = match i % 4 {
                0 => &mut r.r_q,
                1 => &mut r.r_qd,
                2 => &mut r.r_q_dot,
                _ => &mut o.momentum,
            };
            band(&mut b[(i / 4) % 2], i / 8, v)
        }),
        ("observer duration", |m, i, v| {
            let o = &mut m.observer;
            let field = match i % 3 {
                0 => &mut o.isolation_window_s,
                1 => &mut o.alpha_tau_s,
                _ => &mut o.clear_after_s,
            };
            *field = v;
            finite(v) && v >= 0.0
        }),
        ("cusum gain", |m, _, v| {
            // Scaled so that the draws reach K_O·Δt = 1 (K_O = 100/s) from both sides.
            m.cusum.k_o = v * 10.0;
            cusum_invariants(&m.cusum).is_ok()
        }),
        ("cusum coefficient", |m, i, v| {
            let b = &mut m.cusum.beta[i % 2];
            let n = b.len();
            b[(i / 2) % n] = v;
            cusum_invariants(&m.cusum).is_ok()
        }),
        ("cusum σ", |m, i, v| {
            m.cusum.sigma[i % 2][(i / 2) % 2] = v;
            cusum_invariants(&m.cusum).is_ok()
        }),
        ("cusum bank", |m, i, v| {
            let n = m.cusum.bank.len();
            m.cusum.bank[i % n] = v / 10.0;
            cusum_invariants(&m.cusum).is_ok()
        }),
        ("cusum threshold", |m, i, v| {
            let n = m.cusum.h.len();
            m.cusum.h[i % n] = v;
            cusum_invariants(&m.cusum).is_ok()
        }),
        ("cusum clearing threshold", |m, _, v| {
            m.cusum.h_clear = v;
            cusum_invariants(&m.cusum).is_ok()
        }),
        ("cusum arm_after_s", |m, _, v| {
            m.cusum.arm_after_s = v;
            cusum_invariants(&m.cusum).is_ok()
        }),
    ]
}

/// One parameter of the shipped model set to a value around its rule's edge, written with a
/// valid frame and CRC: the file loads exactly when the documented rules accept the value.
#[test]
fn model_parameters_are_accepted_exactly_by_the_documented_rules() {
    let good = default_model();
    let edits = edits();
    let value = prop_oneof![
        4 => -10.0..10.0f64,
        1 => Just(0.0),
        1 => Just(-0.0),
        1 => Just(f64::MIN_POSITIVE),
        1 => Just(-f64::MIN_POSITIVE),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(1e300),
        1 => Just(-1e300),
        1 => Just(10.0),
        1 => Just(ulp_below(10.0)),
    ];
    let tally = RefCell::new(BTreeMap::<&'static str, [u64; 2]>::new());
    runner(MODEL_CASES)
        .run(&(0..edits.len(), any::<usize>(), value), |(e, i, v)| {
            let (name, edit) = edits[e];
            let mut m = good.clone();
            let expect = edit(&mut m, i, v);
            let b = m.to_bytes().map_err(TestCaseError::fail)?;
            let got = ModelFile::from_bytes(&b, "edited");
            prop_assert_eq!(
                got.is_ok(),
                expect,
                "{} (index {}) = {}: {:?}",
                name,
                i,
                v,
                got.err()
            );
            if let Err(e) = got {
                prop_assert!(matches!(e, ModelFileError::Invalid { .. }), "{}", e);
            }
            tally.borrow_mut().entry(name).or_default()[expect as usize] += 1;
            Ok(())
        })
        .unwrap();
    let t = tally.into_inner();
    eprintln!("model parameters, [refused, accepted] per rule: {t:?}");
    for (name, _) in &edits {
        let [refused, accepted] = t.get(name).copied().unwrap_or_default();
        assert!(
            refused > 0 && accepted > 0,
            "{name}: {refused} refused, {accepted} accepted"
        );
    }
}
