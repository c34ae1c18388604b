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

/// `TickOrder` accepts a tick exactly when it exceeds the last accepted one since the last reset.
#[test]
fn tick_order_accepts_exactly_the_increasing_ticks() {
    // None: the producer restarted (reset); Some(d): the next tick is the last one seen plus d.
    let ops = proptest::collection::vec(
        prop_oneof![1 => Just(None), 12 => (-3i64..=3).prop_map(Some)],
        1..60,
    );
    let counts = RefCell::new([0u64; 2]);
    runner(2_000)
        .run(&ops, |ops| {
            let mut order = TickOrder::default();
            let mut last: Option<u64> = None;
            let mut seen = 1_000u64;
            for op in ops {
                let Some(d) = op else {
                    order.reset();
                    last = None;
                    continue;
                };
                seen = seen.saturating_add_signed(d);
                let expect = last.is_none_or(|l| seen > l);
                let got = order.accept(seen);
                prop_assert_eq!(got.is_ok(), expect, "tick {} after {:?}", seen, last);
                if expect {
                    last = Some(seen);
                }
                prop_assert_eq!(order.last(), last);
                counts.borrow_mut()[got.is_ok() as usize] += 1;
            }
            Ok(())
        })
        .unwrap();
    let [refused, accepted] = counts.into_inner();
    eprintln!("tick order: {accepted} ticks accepted, {refused} refused");
    assert!(
        accepted > 1_000 && refused > 1_000,
        "{accepted} / {refused}"
    );
}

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
// Model files

const HEADER_LEN: usize = 24;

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
