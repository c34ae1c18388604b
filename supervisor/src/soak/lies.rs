//! Misdiagnosis in a soak: episodes in which a lying fdi (`fdi serve --lie KIND`, `fdi::lie`)
//! is swapped in at runtime and out again, and the check that no joint was driven harder than
//! its true fault calls for meanwhile.
//!
//! The safety layer (`[run.guard]`, docs/FTC.md) is what keeps a lie from acting: the soak runs
//! with it on by default, and reports a violation when a lie gets through, so that a soak of a
//! stack without it (or with a weaker one) says so.

use crate::config::{FdiVariant, SwapSpec};
use fdi::methods::Method;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use report::metrics::SwapRecord;
use report::record::Recording;
use serde::{Deserialize, Serialize};

/// The lies of the soak's default stack, one fdi variant each, every one wrapping the honest
/// cusum: with a real fault underneath (the other joint isolated, α̂ doubled, the isolation
/// flipping between the joints) and without (an alarm on a healthy arm whose joint flips).
pub const DEFAULT_LIES: [(&str, &str); 4] = [
    ("liar-wrong-joint", "wrong-joint"),
    ("liar-alpha-double", "alpha-double"),
    ("liar-flip", "flip"),
    ("liar-false-flip", "false-flip:0"),
];

/// The default stack's lying variants.
pub fn default_variants() -> impl Iterator<Item = (String, FdiVariant)> {
    DEFAULT_LIES.iter().map(|(name, lie)| {
        let v = FdiVariant {
            lie: Some((*lie).to_string()),
            ..FdiVariant::method(Method::Cusum)
        };
        (name.to_string(), v)
    })
}

/// A joint counts as over-actuated when its compensation drives it this much harder than its
/// true loss calls for: comp·(1 − α) > this. The honest cusum's α̂ errs by about 0.01 (docs/FDI.md),
/// which at α = 0.8 is a ratio of 1.05; a lie on a healthy joint (α̂ 0.5) is 2.
pub const OVER_ACTUATION: f64 = 1.2;
/// After the true α of a joint falls (a fault cleared or eased), compensation may lag it this
/// long (s) before the joint is judged: the fdi needs its clear time to see that a fault went
/// away, and the rule its ramp. A rise needs no grace: a lagging compensation under-drives.
pub const SETTLE_S: f64 = 6.0;
/// The longest over-actuated stretch a soak tolerates (s): the guard's own confirmation and a
/// reverted rule's ramp take about that long (docs/FTC.md).
pub const OVER_ACTUATION_MAX_S: f64 = 1.0;
/// No swap within this long (s) of a lie episode's swaps: a swap must end before the next begins.
const SWAP_CLEARANCE_S: f64 = 2.0;

/// One planned lie: the variant swapped in at `start` and out at `end` (s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LieEpisode {
    pub start: f64,
    pub end: f64,
    pub variant: String,
}

/// Draws the lie episodes: 4–8 s each, a mean gap of `every` seconds (0: none), the liar chosen
/// at random. Their own random stream (from the seed), so the rest of a seed's schedule is the
/// one it has without lies.
pub fn episodes(seed: u64, duration: f64, every: f64, liars: &[String]) -> Vec<LieEpisode> {
    let mut out = vec![];
    if liars.is_empty() || every <= 0.0 {
        return out;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6c69_6573);
    let round = |x: f64| (x * 100.0).round() / 100.0;
    let mut t = rng.random_range(0.5..1.5) * every;
    while t + 4.0 < duration - SWAP_CLEARANCE_S {
        let len = rng.random_range(4.0..8.0f64);
        let end = (t + len).min(duration - SWAP_CLEARANCE_S);
        let variant = liars[rng.random_range(0..liars.len())].clone();
        out.push(LieEpisode {
            start: round(t),
            end: round(end),
            variant,
        });
        t = end + SWAP_CLEARANCE_S + rng.random_range(0.5..1.5) * every;
    }
    out
}

/// The soak's swaps with its lies: each regular swap moved out of the lie episodes (kept in
/// order, dropped if that pushes it past the end), each episode a swap to its liar and one back
/// to the honest variant in force then.
pub fn merge_swaps(
    active: &str,
    regular: &[SwapSpec],
    lies: &[LieEpisode],
    duration: f64,
) -> Vec<SwapSpec> {
    let clear = |t: f64| {
        lies.iter()
            .find(|e| t > e.start - SWAP_CLEARANCE_S && t < e.end + SWAP_CLEARANCE_S)
            .map(|e| e.end + SWAP_CLEARANCE_S)
    };
    let mut moved: Vec<SwapSpec> = vec![];
    for s in regular {
        let mut t = s
            .time
            .max(moved.last().map_or(0.0, |m| m.time + SWAP_CLEARANCE_S));
        while let Some(after) = clear(t) {
            t = after;
        }
        if t < duration - SWAP_CLEARANCE_S {
            moved.push(SwapSpec {
                time: (t * 100.0).round() / 100.0,
                to: s.to.clone(),
            });
        }
    }
    let mut out = vec![];
    let mut honest = active.to_string();
    let mut regular = moved.into_iter().peekable();
    for e in lies {
        while let Some(s) = regular.next_if(|s| s.time < e.start) {
            honest = s.to.clone();
            out.push(s);
        }
        out.push(SwapSpec {
            time: e.start,
            to: e.variant.clone(),
        });
        out.push(SwapSpec {
            time: e.end,
            to: honest.clone(),
        });
    }
    out.extend(regular);
    out
}

/// The stretches (s) in which a liar was the selected fdi, from the swaps the run did (a swap
/// refused or late moves the stretch with it).
pub fn windows(swaps: &[SwapRecord], liars: &[String], dt: f64, end: f64) -> Vec<(f64, f64)> {
    let mut out = vec![];
    let mut open: Option<f64> = None;
    for s in swaps {
        let t = s.tick as f64 * dt;
        if let Some(a) = open.take() {
            out.push((a, t));
        }
        if liars.contains(&s.to) {
            open = Some(t);
        }
    }
    if let Some(a) = open {
        out.push((a, end));
    }
    out
}

/// The longest stretch of one joint driven harder than its true loss calls for.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct OverActuation {
    pub joint: u32,
    pub from_s: f64,
    pub length_s: f64,
    /// Largest comp·(1 − α) in it.
    pub peak: f64,
}

/// The longest over-actuated stretch over both joints (a joint not judged for [`SETTLE_S`]
/// after its true α fell); None if there is none. `t`, and per joint the recorded
/// compensation factor and true α, one value per tick.
pub fn longest_over_actuation(
    t: &[f64],
    comp: [&[f64]; 2],
    alpha: [&[f64]; 2],
) -> Option<OverActuation> {
    let dt = if t.len() > 1 { t[1] - t[0] } else { 0.0 };
    let mut best: Option<OverActuation> = None;
    for j in 0..2 {
        let (comp, alpha) = (comp[j], alpha[j]);
        let n = t.len().min(comp.len()).min(alpha.len());
        let mut changed_at = f64::NEG_INFINITY;
        let mut run: Option<OverActuation> = None;
        for i in 0..n {
            if i > 0 && alpha[i] < alpha[i - 1] {
                changed_at = t[i];
            }
            let ratio = comp[i] * (1.0 - alpha[i]);
            if t[i] - changed_at >= SETTLE_S && ratio > OVER_ACTUATION {
                let r = run.get_or_insert(OverActuation {
                    joint: j as u32 + 1,
                    from_s: t[i],
                    ..Default::default()
                });
                r.length_s = t[i] - r.from_s + dt;
                r.peak = r.peak.max(ratio);
            } else if let Some(r) = run.take() {
                best = Some(longer(best, r));
            }
        }
        if let Some(r) = run {
            best = Some(longer(best, r));
        }
    }
    best
}

fn longer(a: Option<OverActuation>, b: OverActuation) -> OverActuation {
    match a {
        Some(a) if a.length_s >= b.length_s => a,
        _ => b,
    }
}

/// The soak's over-actuation from its recording.
pub fn over_actuation_of(rec: &Recording) -> anyhow::Result<Option<OverActuation>> {
    Ok(longest_over_actuation(
        rec.col("t")?,
        [rec.col("comp1")?, rec.col("comp2")?],
        [rec.col("alpha1_true")?, rec.col("alpha2_true")?],
    ))
}

/// Ticks over a limit: |τ_j| above the drive's torque limit, |q̇_j| (true) above the velocity
/// limit; a limit of 0 is none. One line per joint and kind that was exceeded.
pub fn limit_violations(
    rec: &Recording,
    torque_limit: [f64; 2],
    qd_limit: [f64; 2],
) -> anyhow::Result<Vec<String>> {
    let mut v = vec![];
    for j in 0..2 {
        for (col, limit, unit) in [
            (format!("tau{}", j + 1), torque_limit[j], "N·m"),
            (format!("qd{}_true", j + 1), qd_limit[j], "rad/s"),
        ] {
            if let Some(line) = over_limit(&col, rec.col(&col)?, limit, unit) {
                v.push(line);
            }
        }
    }
    Ok(v)
}

/// One column against its limit (0: none).
fn over_limit(col: &str, x: &[f64], limit: f64, unit: &str) -> Option<String> {
    if limit <= 0.0 {
        return None;
    }
    let over = x.iter().filter(|x| x.abs() > limit).count();
    (over > 0).then(|| {
        let peak = x.iter().map(|x| x.abs()).fold(0.0, f64::max);
        format!("{col} over its limit {limit} {unit} in {over} ticks (peak {peak:.3})")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn liars() -> Vec<String> {
        DEFAULT_LIES.iter().map(|(n, _)| n.to_string()).collect()
    }

    #[test]
    fn episodes_fit_the_run_and_leave_room_for_the_swaps_around_them() {
        let e = episodes(7, 600.0, 30.0, &liars());
        assert!(e.len() >= 10, "{e:?}");
        for w in e.windows(2) {
            assert!(w[1].start >= w[0].end + SWAP_CLEARANCE_S, "{w:?}");
        }
        for x in &e {
            assert!(
                x.end - x.start >= 4.0 - 1e-9 && x.end - x.start < 8.0,
                "{x:?}"
            );
            assert!(x.end <= 600.0 - SWAP_CLEARANCE_S);
        }
        assert!(episodes(7, 600.0, 0.0, &liars()).is_empty());
        assert!(episodes(7, 600.0, 30.0, &[]).is_empty());
        assert_eq!(episodes(7, 600.0, 30.0, &liars()), e, "seeded");
    }

    #[test]
    fn regular_swaps_step_around_a_lie_and_the_lie_ends_on_the_honest_variant_in_force() {
        let sw = |time: f64, to: &str| SwapSpec {
            time,
            to: to.into(),
        };
        let lies = [LieEpisode {
            start: 10.0,
            end: 15.0,
            variant: "liar".into(),
        }];
        let regular = [sw(5.0, "b"), sw(12.0, "a"), sw(30.0, "b")];
        let got = merge_swaps("a", &regular, &lies, 60.0);
        assert_eq!(
            got,
            vec![
                sw(5.0, "b"),
                sw(10.0, "liar"),
                sw(15.0, "b"),
                sw(17.0, "a"),
                sw(30.0, "b")
            ]
        );
        // A swap pushed past the end is dropped; a lie with no regular swap before it returns
        // to the active variant.
        let got = merge_swaps("a", &[sw(14.0, "b")], &lies, 18.0);
        assert_eq!(got, vec![sw(10.0, "liar"), sw(15.0, "a")]);
    }

    #[test]
    fn lie_windows_follow_the_swaps_done() {
        let rec = |tick: u64, from: &str, to: &str| SwapRecord {
            tick,
            from: from.into(),
            to: to.into(),
            duration_ms: 0.0,
            gap_ticks: 0,
        };
        let liars = vec!["liar".to_string()];
        let swaps = [
            rec(500, "a", "b"),
            rec(1000, "b", "liar"),
            rec(1600, "liar", "b"),
            rec(3000, "b", "liar"),
        ];
        assert_eq!(
            windows(&swaps, &liars, 0.01, 40.0),
            vec![(10.0, 16.0), (30.0, 40.0)]
        );
    }

    #[test]
    fn over_actuation_is_judged_against_the_true_loss_once_it_has_settled() {
        // 20 s at 100 Hz: joint 1 loses 50 % at 2 s, joint 2 healthy throughout.
        let t: Vec<f64> = (0..2000).map(|i| i as f64 * 0.01).collect();
        let a1: Vec<f64> = t
            .iter()
            .map(|&x| if x >= 2.0 { 0.5 } else { 0.0 })
            .collect();
        let a2 = vec![0.0; t.len()];
        // Honest compensation of joint 1 (comp 2 = 1/(1 − 0.5)): not over-actuated.
        let c1: Vec<f64> = a1.iter().map(|a| 1.0 / (1.0 - a)).collect();
        let ones = vec![1.0; t.len()];
        assert_eq!(longest_over_actuation(&t, [&c1, &ones], [&a1, &a2]), None);
        // A lie boosting healthy joint 2 to 2.0 over 10–11.5 s, and to 1.5 over 14–14.5 s.
        let c2: Vec<f64> = t
            .iter()
            .map(|&x| match x {
                x if (10.0..11.5).contains(&x) => 2.0,
                x if (14.0..14.5).contains(&x) => 1.5,
                _ => 1.0,
            })
            .collect();
        let o = longest_over_actuation(&t, [&c1, &c2], [&a1, &a2]).unwrap();
        assert_eq!(o.joint, 2);
        assert!(
            (o.from_s - 10.0).abs() < 1e-9 && (o.length_s - 1.5).abs() < 1e-6,
            "{o:?}"
        );
        assert_eq!(o.peak, 2.0);
        // Joint 1's loss clears at 12 s: a compensation still at 2 is lag for SETTLE_S (12–18 s),
        // judged after (19–19.5 s); a boost right at a fault's onset (4 at 2–2.6 s) is judged.
        let a1c: Vec<f64> = t
            .iter()
            .map(|&x| if (2.0..12.0).contains(&x) { 0.5 } else { 0.0 })
            .collect();
        let c1c: Vec<f64> = t
            .iter()
            .map(|&x| match x {
                x if (2.0..2.6).contains(&x) => 4.0,
                x if (2.6..16.0).contains(&x) => 2.0,
                x if (19.0..19.5).contains(&x) => 2.0,
                _ => 1.0,
            })
            .collect();
        let o = longest_over_actuation(&t, [&c1c, &ones], [&a1c, &a2]).unwrap();
        assert_eq!(o.joint, 1);
        assert!(
            (o.from_s - 2.0).abs() < 1e-9 && (o.length_s - 0.6).abs() < 1e-6,
            "{o:?}"
        );
        assert_eq!(o.peak, 2.0);
        let c1d: Vec<f64> = c1c
            .iter()
            .zip(&t)
            .map(|(&c, &x)| if (2.0..2.6).contains(&x) { 2.0 } else { c })
            .collect();
        let o = longest_over_actuation(&t, [&c1d, &ones], [&a1c, &a2]).unwrap();
        assert!(
            (o.from_s - 19.0).abs() < 1e-9 && (o.length_s - 0.5).abs() < 1e-6,
            "{o:?}"
        );
    }

    #[test]
    fn a_limit_of_zero_is_none_and_an_excess_is_named_with_its_peak() {
        let x = [1.0, -90.0, 50.0, 88.0];
        assert_eq!(over_limit("tau1", &x, 0.0, "N·m"), None);
        assert_eq!(over_limit("tau1", &x, 100.0, "N·m"), None);
        assert_eq!(
            over_limit("tau1", &x, 87.0, "N·m").as_deref(),
            Some("tau1 over its limit 87 N·m in 2 ticks (peak 90.000)")
        );
    }
}
