//! Property-based fuzzing of everything that decodes outside input: sample validation, model
//! files and configs. Each must answer garbage with an error, never a panic, and must accept
//! exactly what its documented rules accept.
//!
//! - Samples: structure-aware generators (a valid header, then every field drawn around its
//!   accepted range: inside, on the edges, one ulp outside, NaN, ±inf, huge, negative) against
//!   an oracle that restates the acceptance rules independently of `ipc_types::validate`. Each
//!   run asserts that both branches occur and that every rule rejected something. Raw bytes
//!   with a forced valid header exercise the same oracle on arbitrary bit patterns.
//! - Model files: mutations of the shipped model whose frame and CRC are recomputed, so that the
//!   bincode decoder and `validate()` see the hostile payload; an accepted mutant must satisfy
//!   the documented model invariants and run through every diagnoser without a panic. Single
//!   parameters set to edge values are checked against the validation rules one by one.
//!   (Allocation bounds of hostile length prefixes: `fuzz_alloc.rs`.)
//! - Configs: random and mutated TOML must give an error or a config, never a panic.

use fdi::anfis::Anfis;
use fdi::anfis_file::{AnfisFile, AnfisFileError};
use fdi::manfis::{ManfisDiagnoser, Variant};
use fdi::model_file::{ModelFile, ModelFileError};
use fdi::observer::Observer;
use fdi::Diagnoser;
use ipc_types::validate::{self, SampleError, TickOrder};
use ipc_types::{
    FaultCommand, FdiSample, GainsSample, GuardEventSample, Header, StateSample, TorqueSample, DT,
    LAYOUT_VERSION,
};
use plant::fault::{FaultError, FaultState};
use proptest::prelude::*;
use proptest::test_runner::{Config as RunnerConfig, TestRunner};
use std::cell::RefCell;
use std::collections::BTreeMap;
use supervisor::config::Config;

const SAMPLE_CASES: u32 = 20_000;
const MODEL_CASES: u32 = 3_000;

/// The environment variable that replays a run: its value seeds every property test.
const SEED_VAR: &str = "FTC_PROPTEST_SEED";

/// Where a failing case's seed is kept: replayed first by every later run, and committed
/// (docs/TESTING.md, "Replaying a property-test failure").
const REGRESSIONS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/proptest-regressions/fuzz.txt");

/// The seed of this run: `FTC_PROPTEST_SEED` if set, else a fresh one. A bad value is an error,
/// not a silent fresh seed, so that a replay cannot quietly test something else.
fn seed(var: Option<&str>) -> u64 {
    match var {
        Some(v) => v
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("{SEED_VAR}={v:?} is not an unsigned 64-bit integer")),
        None => {
            use std::hash::{BuildHasher, Hasher};
            std::collections::hash_map::RandomState::new()
                .build_hasher()
                .finish()
        }
    }
}

/// Seeded from `FTC_PROPTEST_SEED` (printed here: the test harness shows it beside a failure),
/// failing cases saved to `tests/proptest-regressions/fuzz.txt`.
fn config(cases: u32) -> RunnerConfig {
    let seed = seed(std::env::var(SEED_VAR).ok().as_deref());
    eprintln!("proptest seed {seed}: replay with {SEED_VAR}={seed}");
    seeded(cases, seed)
}

fn seeded(cases: u32, seed: u64) -> RunnerConfig {
    RunnerConfig {
        cases,
        rng_seed: proptest::test_runner::RngSeed::Fixed(seed),
        failure_persistence: Some(Box::new(
            proptest::test_runner::FileFailurePersistence::Direct(REGRESSIONS),
        )),
        ..RunnerConfig::default()
    }
}

fn runner(cases: u32) -> TestRunner {
    TestRunner::new(config(cases))
}

// ---------------------------------------------------------------------------------------------
// Sample generators

/// The next float above a finite `x` (`f64::next_up` needs a newer toolchain than the MSRV).
fn ulp_above(x: f64) -> f64 {
    if x == 0.0 {
        f64::from_bits(1)
    } else if x > 0.0 {
        f64::from_bits(x.to_bits() + 1)
    } else {
        f64::from_bits(x.to_bits() - 1)
    }
}

fn ulp_below(x: f64) -> f64 {
    -ulp_above(-x)
}

/// A field value around the range [lo, hi] its receivers accept: mostly inside, so that whole
/// samples (up to eleven checked floats) pass often enough, otherwise on the edges, one ulp
/// outside, NaN, ±inf, huge, negative or any bit pattern at all.
fn around(lo: f64, hi: f64) -> BoxedStrategy<f64> {
    prop_oneof![
        60 => lo..=hi,
        2 => Just(lo),
        2 => Just(hi),
        1 => Just(ulp_below(lo)),
        1 => Just(ulp_above(hi)),
        1 => Just(f64::NAN),
        1 => Just(-f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => prop_oneof![Just(f64::MAX), Just(-f64::MAX), Just(1e300), Just(-1e300)],
        1 => -1e12..-1e-12f64,
        1 => any::<f64>(),
    ]
    .boxed()
}

fn pair(lo: f64, hi: f64) -> impl Strategy<Value = [f64; 2]> {
    [around(lo, hi), around(lo, hi)]
}

/// A header of this layout version with a plausible tick; one in thirty-one of another version.
fn header() -> impl Strategy<Value = Header> {
    (
        prop_oneof![30 => Just(LAYOUT_VERSION), 1 => any::<u32>()],
        any::<u32>(),
        0u64..10_000_000,
        any::<u64>(),
    )
        .prop_map(|(layout_version, instance, tick, stamp_ns)| Header {
            layout_version,
            instance,
            tick,
            stamp_ns,
        })
}

fn state_sample() -> impl Strategy<Value = StateSample> {
    (
        header(),
        any::<[u64; 2]>(),
        around(-1e9, 1e9),
        pair(-1e3, 1e3),
        pair(-1e4, 1e4),
        pair(-1e6, 1e6),
        pair(-1e6, 1e6),
        pair(-1.0, 1.0),
        any::<[u64; 5]>(),
        (pair(-1e3, 1e3), pair(-1e4, 1e4)),
    )
        .prop_map(
            |(header, w, t, q, qd, tau_cmd_prev, tau_applied_prev, fault_alpha, u, truth)| {
                StateSample {
                    header,
                    deadline_ns: w[0],
                    wake_ns: w[1],
                    t,
                    q,
                    qd,
                    tau_cmd_prev,
                    tau_applied_prev,
                    fault_alpha,
                    torque_tick_prev: u[0],
                    deadline_misses: u[1],
                    safety_mode: u[2],
                    compute_ns: u[3],
                    rtt_prev_ns: u[4],
                    q_true: truth.0,
                    qd_true: truth.1,
                }
            },
        )
}

fn torque_sample() -> impl Strategy<Value = TorqueSample> {
    (
        header(),
        any::<[u64; 3]>(),
        pair(-1e6, 1e6),
        pair(-1e3, 1e3),
        pair(-1e4, 1e4),
        [pair(-1e7, 1e7), pair(-1e7, 1e7), pair(-1e7, 1e7)],
        pair(1.0, 100.0),
    )
        .prop_map(
            |(header, u, tau, q_ref, qd_ref, [kp, ki, kv], comp)| TorqueSample {
                header,
                state_stamp_ns: u[0],
                tau,
                q_ref,
                qd_ref,
                kp,
                ki,
                kv,
                comp,
                gains_seq: u[1],
                compute_ns: u[2],
            },
        )
}

fn fdi_sample() -> impl Strategy<Value = FdiSample> {
    (
        header(),
        any::<[u64; 3]>(),
        pair(-1e3, 1e3),
        pair(-1e4, 1e4),
        pair(-1e4, 1e4),
        pair(-1e6, 1e6),
        pair(-10.0, 10.0),
        prop_oneof![20 => 0u32..=2, 1 => 3u32..=4, 1 => any::<u32>()],
        any::<[u32; 3]>(),
    )
        .prop_map(
            |(header, u, r_q, r_qd, r_q_dot, f_hat, alpha_hat, isolated_joint, w)| FdiSample {
                header,
                state_stamp_ns: u[0],
                r_q,
                r_qd,
                r_q_dot,
                f_hat,
                alpha_hat,
                alarm: w[0],
                isolated_joint,
                detection_tick: u[1],
                valid: w[1],
                method: w[2],
                compute_ns: u[2],
            },
        )
}

fn gains_sample() -> impl Strategy<Value = GainsSample> {
    (
        header(),
        any::<[u64; 3]>(),
        pair(-1e7, 1e7),
        pair(-1e7, 1e7),
        pair(-1e7, 1e7),
        pair(1.0, 100.0),
    )
        .prop_map(|(header, u, kp, ki, kv, comp)| GainsSample {
            header,
            seq: u[0],
            effective_tick: u[1],
            kp,
            ki,
            kv,
            comp,
            fdi_stamp_ns: u[2],
        })
}

/// A safety monitor decision: mostly a joint of the arm, a verdict with a reason that goes with
/// it and the right `reason_joint`, often another pairing, an unknown code or a wrong joint,
/// a figure around ±1e6 or NaN.
fn guard_event() -> impl Strategy<Value = GuardEventSample> {
    const PAIRS: [(u32, u32); 7] = [(1, 1), (1, 2), (2, 3), (3, 6), (4, 4), (4, 5), (5, 7)];
    let code =
        |n: u32| prop_oneof![10 => 1u32..=n, 1 => Just(0u32), 1 => Just(n + 1), 1 => any::<u32>()];
    // None: the reason's own joint (1 or 2 for error-grew, else 0).
    let reason_joint = prop_oneof![6 => Just(None), 1 => (0u32..=3).prop_map(Some), 1 => any::<u32>().prop_map(Some)];
    (
        header(),
        any::<[u64; 2]>(),
        around(-1e9, 1e9),
        prop_oneof![10 => 1u32..=2, 1 => Just(0u32), 1 => Just(3u32), 1 => any::<u32>()],
        prop_oneof![6 => proptest::sample::select(PAIRS.to_vec()), 1 => (code(5), code(7))],
        reason_joint,
        prop_oneof![4 => around(-1e6, 1e6), 1 => Just(f64::NAN)],
    )
        .prop_map(
            |(header, u, t, joint, (verdict, reason), reason_joint, value)| GuardEventSample {
                header,
                state_stamp_ns: u[0],
                t,
                joint,
                verdict,
                reason,
                reason_joint: reason_joint.unwrap_or(if reason == 5 {
                    1 + (u[1] % 2) as u32
                } else {
                    0
                }),
                value,
                seq: u[1],
            },
        )
}

fn fault_command() -> impl Strategy<Value = FaultCommand> {
    (
        header(),
        prop_oneof![10 => 1u32..=2, 1 => Just(0u32), 1 => Just(3u32), 1 => any::<u32>()],
        prop_oneof![10 => 0u32..=2, 1 => Just(3u32), 1 => any::<u32>()],
        around(0.0, 1.0),
        around(0.0, 1e6),
        any::<u64>(),
        (around(0.0, 100.0), around(0.0, 100.0), around(0.0, 1.0)),
    )
        .prop_map(
            |(header, joint, family, alpha, start_time, seq, (ramp_s, period_s, duty))| {
                FaultCommand {
                    header,
                    joint,
                    family,
                    alpha,
                    start_time,
                    seq,
                    ramp_s,
                    period_s,
                    duty,
                }
            },
        )
}

// ---------------------------------------------------------------------------------------------
// The oracle: the acceptance rules restated

/// Which of a sample's rules it breaks. The rules restate `ipc_types::validate` and the table of
/// docs/RELIABILITY.md ("NaN / ±inf / absurd values in any sample … refused"): each checked
/// float lies in a closed range, written here as two comparisons (false for NaN) where the
/// validators use `is_finite` and `abs`.
#[derive(Default)]
struct Rules {
    checked: Vec<&'static str>,
    broken: Vec<&'static str>,
}

impl Rules {
    fn rule(&mut self, field: &'static str, holds: bool) -> &mut Self {
        self.checked.push(field);
        if !holds {
            self.broken.push(field);
        }
        self
    }

    fn range(&mut self, field: &'static str, v: &[f64], lo: f64, hi: f64) -> &mut Self {
        self.rule(field, v.iter().all(|&x| lo <= x && x <= hi))
    }

    fn header(h: &Header) -> Self {
        let mut r = Rules::default();
        r.rule("layout_version", h.layout_version == LAYOUT_VERSION);
        r
    }
}

fn state_rules(s: &StateSample) -> Rules {
    let mut r = Rules::header(&s.header);
    r.range("t", &[s.t], -1e9, 1e9)
        .range("q", &s.q, -1e3, 1e3)
        .range("qd", &s.qd, -1e4, 1e4)
        .range("tau_cmd_prev", &s.tau_cmd_prev, -1e6, 1e6)
        .range("tau_applied_prev", &s.tau_applied_prev, -1e6, 1e6)
        .range("fault_alpha", &s.fault_alpha, -1.0, 1.0)
        .range("q_true", &s.q_true, -1e3, 1e3)
        .range("qd_true", &s.qd_true, -1e4, 1e4);
    r
}

fn torque_rules(s: &TorqueSample) -> Rules {
    let mut r = Rules::header(&s.header);
    r.range("tau", &s.tau, -1e6, 1e6)
        .range("q_ref", &s.q_ref, -1e3, 1e3)
        .range("qd_ref", &s.qd_ref, -1e4, 1e4);
    r
}

fn fdi_rules(s: &FdiSample) -> Rules {
    let mut r = Rules::header(&s.header);
    r.range("r_q", &s.r_q, -1e3, 1e3)
        .range("r_qd", &s.r_qd, -1e4, 1e4)
        .range("r_q_dot", &s.r_q_dot, -1e4, 1e4)
        .range("f_hat", &s.f_hat, -1e6, 1e6)
        .range("alpha_hat", &s.alpha_hat, -10.0, 10.0)
        .rule("isolated_joint", matches!(s.isolated_joint, 0..=2));
    r
}

fn gains_rules(s: &GainsSample) -> Rules {
    let mut r = Rules::header(&s.header);
    r.range("kp", &s.kp, -1e7, 1e7)
        .range("ki", &s.ki, -1e7, 1e7)
        .range("kv", &s.kv, -1e7, 1e7)
        .range("comp", &s.comp, 1.0, 100.0);
    r
}

/// A decision as docs/INTERFACES.md ("ftc.GuardEvent.v2") states the rules: the pairs of
/// verdict (1 allowed, 2 vetoed, 3 held, 4 reverted, 5 released) and reason written out here,
/// not taken from `ipc_types::guard`.
fn guard_rules(s: &GuardEventSample) -> Rules {
    let mut r = Rules::header(&s.header);
    let pair_ok = matches!(
        (s.verdict, s.reason),
        (1, 1 | 2) | (2, 3) | (3, 6) | (4, 4 | 5) | (5, 7)
    );
    let reason_joint_ok = if s.reason == 5 {
        s.reason_joint == 1 || s.reason_joint == 2
    } else {
        s.reason_joint == 0
    };
    r.range("t", &[s.t], -1e9, 1e9)
        .rule("joint", s.joint == 1 || s.joint == 2)
        .rule("verdict", (1..=5).contains(&s.verdict))
        .rule("reason", pair_ok)
        .rule("reason_joint", reason_joint_ok)
        .rule(
            "value",
            s.value.is_nan() || (-1e6 <= s.value && s.value <= 1e6),
        );
    r
}

/// A fault command's fields as the plant checks them (`FaultState::schedule`; the layout
/// version is checked by the plant's receive loop before it). α in [0, 1): 1 would remove the
/// joint's torque altogether.
fn fault_rules(c: &FaultCommand) -> Rules {
    let mut r = Rules::default();
    r.rule("joint", c.joint == 1 || c.joint == 2)
        .rule("alpha", 0.0 <= c.alpha && c.alpha < 1.0)
        .rule(
            "start_time",
            f64::NEG_INFINITY < c.start_time && c.start_time < f64::INFINITY,
        )
        .rule("family", c.family <= 2);
    // Each family's own parameters; those of the other families are ignored.
    match c.family {
        1 => {
            r.rule("ramp_s", c.ramp_s > 0.0 && c.ramp_s < f64::INFINITY);
        }
        2 => {
            r.rule("period_s", c.period_s > 0.0 && c.period_s < f64::INFINITY)
                .rule("duty", c.duty > 0.0 && c.duty < 1.0);
        }
        _ => {}
    }
    r
}

/// The field a validator's error names.
fn named(e: SampleError) -> &'static str {
    match e {
        SampleError::LayoutVersion { .. } => "layout_version",
        SampleError::NotFinite { field, .. }
        | SampleError::Absurd { field, .. }
        | SampleError::Invalid { field, .. } => field,
        SampleError::OutOfOrder { .. } => "tick",
    }
}

fn fault_named(e: FaultError) -> &'static str {
    match e {
        FaultError::Joint(_) => "joint",
        FaultError::Alpha(_) => "alpha",
        FaultError::Start(_) => "start_time",
        FaultError::Full => "queue",
        FaultError::Family(_) => "family",
        FaultError::Ramp(_) => "ramp_s",
        FaultError::Period(_) => "period_s",
        FaultError::Duty(_) => "duty",
    }
}

fn schedule(c: &FaultCommand) -> Result<(), &'static str> {
    FaultState::default()
        .schedule_command(c)
        .map_err(fault_named)
}

#[derive(Debug, Default)]
struct Tally {
    cases: u64,
    accepted: u64,
    /// Rejections per field the validator named.
    rejected: BTreeMap<&'static str, u64>,
}

impl Tally {
    fn rejected(&self) -> u64 {
        self.rejected.values().sum()
    }

    fn report(&self, name: &str) {
        eprintln!(
            "{name}: {} cases, {} accepted ({:.1} %), {} rejected; rejections by field {:?}",
            self.cases,
            self.accepted,
            100.0 * self.accepted as f64 / self.cases as f64,
            self.rejected(),
            self.rejected
        );
    }
}

/// Runs `validator` against the oracle on every generated sample: accepted exactly when no rule
/// is broken, and a rejection names a broken rule.
fn differential<T: std::fmt::Debug>(
    strategy: impl Strategy<Value = T>,
    cases: u32,
    validator: impl Fn(&T) -> Result<(), &'static str>,
    oracle: impl Fn(&T) -> Rules,
) -> (Tally, Vec<&'static str>) {
    let tally = RefCell::new(Tally::default());
    let checked = RefCell::new(Vec::new());
    runner(cases)
        .run(&strategy, |s| {
            let rules = oracle(&s);
            let got = validator(&s);
            prop_assert_eq!(
                got.is_ok(),
                rules.broken.is_empty(),
                "validator says {:?}, broken rules {:?}, sample {:?}",
                got,
                rules.broken,
                s
            );
            if let Err(field) = got {
                prop_assert!(
                    rules.broken.contains(&field),
                    "rejected for '{}', broken rules {:?}",
                    field,
                    rules.broken
                );
            }
            let mut t = tally.borrow_mut();
            t.cases += 1;
            match got {
                Ok(()) => t.accepted += 1,
                Err(field) => *t.rejected.entry(field).or_default() += 1,
            }
            *checked.borrow_mut() = rules.checked;
            Ok(())
        })
        .unwrap();
    (tally.into_inner(), checked.into_inner())
}

/// Both branches occur often, and every rule of the oracle rejected at least one sample (a
/// validator that skipped a field would let samples through that the oracle rejects, and fail
/// above; this makes sure the generator reaches every field).
fn assert_structure_aware(name: &str, tally: &Tally, checked: &[&'static str]) {
    tally.report(name);
    let min = tally.cases / 20;
    assert!(tally.accepted >= min, "{name}: too few accepted: {tally:?}");
    assert!(
        tally.rejected() >= min,
        "{name}: too few rejected: {tally:?}"
    );
    for field in checked {
        assert!(
            tally.rejected.contains_key(field),
            "{name}: no sample was rejected for '{field}': {tally:?}"
        );
    }
}

#[test]
fn state_validation_accepts_exactly_the_in_range_samples() {
    let (t, checked) = differential(
        state_sample(),
        SAMPLE_CASES,
        |s| validate::state(s).map_err(named),
        state_rules,
    );
    assert_structure_aware("state", &t, &checked);
}

#[test]
fn torque_validation_accepts_exactly_the_in_range_samples() {
    let (t, checked) = differential(
        torque_sample(),
        SAMPLE_CASES,
        |s| validate::torque(s).map_err(named),
        torque_rules,
    );
    assert_structure_aware("torque", &t, &checked);
}

#[test]
fn fdi_validation_accepts_exactly_the_in_range_samples() {
    let (t, checked) = differential(
        fdi_sample(),
        SAMPLE_CASES,
        |s| validate::fdi(s).map_err(named),
        fdi_rules,
    );
    assert_structure_aware("fdi", &t, &checked);
}

#[test]
fn gains_validation_accepts_exactly_the_in_range_samples() {
    let (t, checked) = differential(
        gains_sample(),
        SAMPLE_CASES,
        |s| validate::gains(s).map_err(named),
        gains_rules,
    );
    assert_structure_aware("gains", &t, &checked);
}

#[test]
fn guard_event_validation_accepts_exactly_the_decisions_the_monitor_can_make() {
    let (t, checked) = differential(
        guard_event(),
        SAMPLE_CASES,
        |s| validate::guard_event(s).map_err(named),
        guard_rules,
    );
    assert_structure_aware("guard event", &t, &checked);
}

#[test]
fn fault_commands_are_scheduled_exactly_when_in_range() {
    let (t, checked) = differential(fault_command(), SAMPLE_CASES, schedule, fault_rules);
    assert_structure_aware("fault command", &t, &checked);
}

#[path = "fuzz/tick_order.rs"]
mod tick_order;

/// # Safety
/// Only for `repr(C)` types with integer and float fields alone, so that every bit pattern is
/// a value: the ipc-types samples are (and a corrupt sample in shared memory is exactly this).
unsafe trait Pod: Default {}
// SAFETY: repr(C), u32 / u64 / f64 fields only.
unsafe impl Pod for StateSample {}
// SAFETY: as above.
unsafe impl Pod for TorqueSample {}
// SAFETY: as above.
unsafe impl Pod for FdiSample {}
// SAFETY: as above.
unsafe impl Pod for GainsSample {}
// SAFETY: as above.
unsafe impl Pod for FaultCommand {}
// SAFETY: as above.
unsafe impl Pod for GuardEventSample {}

/// `b` copied over a default `T`, then the header forced to this layout version.
fn raw<T: Pod>(b: &[u8], header: impl FnOnce(&mut T) -> &mut Header) -> T {
    let mut s = T::default();
    let n = std::mem::size_of::<T>().min(b.len());
    // SAFETY: n bytes fit both, and every bit pattern is a T (Pod).
    unsafe { std::ptr::copy_nonoverlapping(b.as_ptr(), &mut s as *mut T as *mut u8, n) };
    header(&mut s).layout_version = LAYOUT_VERSION;
    s
}

proptest! {
    #![proptest_config(config(SAMPLE_CASES))]

    /// Arbitrary bit patterns behind a forced valid header: the validators get past the header
    /// and must still agree with the oracle (almost all such samples break some rule).
    #[test]
    fn raw_bytes_behind_a_valid_header_agree_with_the_rules(b in proptest::collection::vec(any::<u8>(), std::mem::size_of::<StateSample>())) {
        let s: StateSample = raw(&b, |s: &mut StateSample| &mut s.header);
        let r = validate::state(&s).map_err(named);
        prop_assert_eq!(r.is_ok(), state_rules(&s).broken.is_empty(), "{:?}", s);
        prop_assert_ne!(r, Err("layout_version"));

        let s: TorqueSample = raw(&b, |s: &mut TorqueSample| &mut s.header);
        let r = validate::torque(&s).map_err(named);
        prop_assert_eq!(r.is_ok(), torque_rules(&s).broken.is_empty(), "{:?}", s);
        prop_assert_ne!(r, Err("layout_version"));

        let s: FdiSample = raw(&b, |s: &mut FdiSample| &mut s.header);
        let r = validate::fdi(&s).map_err(named);
        prop_assert_eq!(r.is_ok(), fdi_rules(&s).broken.is_empty(), "{:?}", s);
        prop_assert_ne!(r, Err("layout_version"));

        let s: GainsSample = raw(&b, |s: &mut GainsSample| &mut s.header);
        let r = validate::gains(&s).map_err(named);
        prop_assert_eq!(r.is_ok(), gains_rules(&s).broken.is_empty(), "{:?}", s);
        prop_assert_ne!(r, Err("layout_version"));

        let s: GuardEventSample = raw(&b, |s: &mut GuardEventSample| &mut s.header);
        let r = validate::guard_event(&s).map_err(named);
        prop_assert_eq!(r.is_ok(), guard_rules(&s).broken.is_empty(), "{:?}", s);
        prop_assert_ne!(r, Err("layout_version"));

        let c: FaultCommand = raw(&b, |c: &mut FaultCommand| &mut c.header);
        prop_assert_eq!(schedule(&c).is_ok(), fault_rules(&c).broken.is_empty(), "{:?}", c);
    }
}

// ---------------------------------------------------------------------------------------------
// Model files (the mutants and the restated rules: fuzz/model_files.rs)

#[path = "fuzz/model_files.rs"]
mod model_files;
use model_files::HEADER_LEN;

proptest! {
    #![proptest_config(config(MODEL_CASES))]

    /// Without a recomputed CRC any changed payload byte is a checksum error, and a cut file is
    /// truncated: the frame catches what it is there to catch.
    #[test]
    fn model_file_frame_refuses_flipped_and_truncated_files(pos in any::<usize>(), byte in 1u8..=255, cut in any::<usize>()) {
        let good = fdi::methods::DEFAULT_MODEL;
        let mut b = good.to_vec();
        let p = HEADER_LEN + pos % (b.len() - HEADER_LEN);
        b[p] ^= byte;
        let r = ModelFile::from_bytes(&b, "flipped");
        prop_assert!(matches!(r, Err(ModelFileError::Checksum { .. })), "byte {}: {:?}", p, r.err());
        let t = &good[..cut % good.len()];
        let r = ModelFile::from_bytes(t, "truncated");
        prop_assert!(r.is_err());
    }

    #[test]
    fn model_file_decoder_never_panics_on_garbage(b in proptest::collection::vec(any::<u8>(), 0..512)) {
        prop_assert!(ModelFile::from_bytes(&b, "garbage").is_err());
    }

    #[test]
    fn config_loader_never_panics(text in "[\\[\\]a-z_=\\.\" 0-9\\n{},-]{0,200}") {
        let _ = Config::from_toml_str(&text, "fuzz");
    }

    #[test]
    fn config_loader_never_panics_on_mutated_default(pos in 0usize..4000, c in any::<char>()) {
        let mut t: Vec<char> = supervisor::config::DEFAULT_TOML.chars().collect();
        let p = pos % t.len();
        t[p] = c;
        let s: String = t.into_iter().collect();
        let _ = Config::from_toml_str(&s, "fuzz");
    }
}

/// The oracle's own edges, so that a wrong restatement cannot agree with a wrong validator by
/// accident: values on the limits pass, one ulp outside does not.
#[test]
fn the_oracle_draws_the_documented_edges() {
    let mut s = StateSample {
        header: Header::new(1, 0),
        q: [1e3, -1e3],
        fault_alpha: [1.0, -1.0],
        ..Default::default()
    };
    assert!(state_rules(&s).broken.is_empty());
    assert!(validate::state(&s).is_ok());
    s.q[0] = ulp_above(1e3);
    assert_eq!(state_rules(&s).broken, ["q"]);
    assert_eq!(validate::state(&s).map_err(named), Err("q"));
    let g = GainsSample {
        header: Header::new(1, 0),
        comp: [1.0, ulp_below(1.0)],
        ..Default::default()
    };
    assert_eq!(gains_rules(&g).broken, ["comp"]);
    assert_eq!(validate::gains(&g).map_err(named), Err("comp"));
    let c = FaultCommand {
        joint: 2,
        alpha: 1.0,
        ..Default::default()
    };
    assert_eq!(fault_rules(&c).broken, ["alpha"]);
    assert_eq!(schedule(&c), Err("alpha"));
}

/// A run is replayable: the same seed draws the same cases, another seed others, and failures
/// are written to the committed regressions file.
#[test]
fn a_seeded_run_draws_the_same_cases_again() {
    use proptest::strategy::ValueTree;
    let draw = |seed: u64| {
        let mut r = TestRunner::new(seeded(50, seed));
        let strategy = proptest::collection::vec(any::<u64>(), 4);
        (0..50)
            .map(|_| strategy.new_tree(&mut r).unwrap().current())
            .collect::<Vec<_>>()
    };
    assert_eq!(draw(42), draw(42));
    assert_ne!(draw(42), draw(43));
    assert_eq!(seed(Some("42")), 42);
    assert_eq!(seed(Some(" 7\n")), 7);
    let c = config(1);
    let p = c.failure_persistence.expect("failures are persisted");
    assert_eq!(format!("{p:?}"), format!("Direct({REGRESSIONS:?})"));
    assert!(REGRESSIONS.ends_with("tests/proptest-regressions/fuzz.txt"));
}

#[test]
#[should_panic(expected = "FTC_PROPTEST_SEED=\"x1\" is not an unsigned 64-bit integer")]
fn a_malformed_seed_is_refused() {
    seed(Some("x1"));
}
