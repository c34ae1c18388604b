//! The safety layer between diagnosis and actuation, in the spirit of the Simplex architecture.
//!
//! The verified baseline is the computed-torque PID at its start-up gains without compensation
//! (and the plant's hold/brake safe state below it). The advanced rule (compensation, gain
//! schedule) proposes per-joint targets from whatever process publishes on `NS/fdi`; this monitor
//! decides, tick by tick, how much of each target may act:
//!
//! - **independent check**: the supervisor runs its own generalized-momentum residual r on the
//!   nominal model from the samples it already receives (q, q̇ and the torque the plant received).
//!   Under a joint fault τ_applied = (1 − α)·τ_cmd, r ≈ −α·τ_cmd through the observer's lag, so a
//!   forgetting least-squares fit of r against the equally lagged command gives the supervisor's
//!   own α̂ per joint. Friction and model mismatch bias that fit (by about +0.1 per joint on the
//!   realistic profile), so the monitor learns each joint's healthy level while no alarm is up
//!   and no target is asked for, and freezes it while one is: the deficit it acts on is the fit
//!   minus that level. An isolation of joint j does not act while that α̂ shows no deficit on j,
//!   and the fdi's α̂ is clamped into a band around the supervisor's: by the supervisor's
//!   estimate, the joint delivers within ±`over` of the torque the baseline asked for,
//!   (1 − over)/(1 − α̂_own) ≤ comp ≤ (1 + over)/(1 − α̂_own); a gain schedule is only capped,
//!   K/K₀ ≤ 1 + α̂_own + over;
//! - **bounds**: compensation at most `comp_max`, and at most what keeps the expected command
//!   within `torque_margin` of the drive's limit;
//! - **plausibility**: once a joint's compensation acts, its torque deficit by the supervisor's
//!   estimate, 1 − comp·(1 − α̂_own), must within `verify_s` be `shrink` smaller than the
//!   deficit without compensation (α̂_own);
//!   and after that no joint's tracking error may grow past `error_growth` times its largest
//!   level over those first `verify_s` (the fault's own transient), plus `error_floor`. Either
//!   failure reverts that joint to the baseline for `lockout_s`;
//! - **limits**: while a joint velocity is beyond `qd_margin` of its limit, or a braking
//!   distance reaches a position limit, no joint's gain or compensation may grow: what is in
//!   force is held (the baseline alone is no safer there; braking is the plant's safe state).
//!
//! Reverting sets the target back to the baseline; the rule's own first-order ramp then takes the
//! gains there, so a revert is as bumpless as a clear. Every decision that changes what a joint is
//! allowed is an event, kept in a fixed-capacity log the supervisor drains each tick.

use crate::guard_log::{GuardEvent, GuardLog, Reason, Verdict};
use arm::ArmParams;
use fdi::momentum::MomentumResidual;
use ipc_types::{StateSample, TorqueSample, DT};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GuardConfig {
    /// Gain of the supervisor's own momentum observer (1/s).
    pub k_o: f64,
    /// Forgetting time of the supervisor's own α̂ fit (s).
    pub window_s: f64,
    /// RMS of the lagged command below which the fit says nothing about a joint (N·m).
    pub min_torque: f64,
    /// Own α̂ (above the healthy level) below which an isolation of the joint is not allowed to
    /// act; once acting, it is vetoed again below half of this (hysteresis).
    pub alpha_min: f64,
    /// How long the deficit must stay above alpha_min before the rule may act (s).
    pub confirm_s: f64,
    /// Time constant of the healthy level once learned (s); the first `level_warmup_s` of
    /// healthy operation are a plain mean.
    pub level_s: f64,
    pub level_warmup_s: f64,
    /// Half-width of the band around the supervisor's own estimate that the fdi's α̂ is
    /// clamped into, as a share of the torque the baseline asks for.
    pub over: f64,
    /// Largest compensation factor, whatever the estimates.
    pub comp_max: f64,
    /// The drive's torque limit per joint (N·m; 0: none) and the share of it compensation may
    /// plan to use.
    pub torque_limit: [f64; 2],
    pub torque_margin: f64,
    /// Joint velocity limits (rad/s; 0: none) and the share of them that reverts.
    pub qd_limit: [f64; 2],
    pub qd_margin: f64,
    /// Joint position limits (rad; min ≥ max: none) and the deceleration braking can count on
    /// (rad/s²).
    pub q_min: [f64; 2],
    pub q_max: [f64; 2],
    pub brake_decel: f64,
    /// Within this time of acting, compensation must have removed `shrink` of the joint's
    /// deficit.
    pub verify_s: f64,
    pub shrink: f64,
    /// After verify_s, a tracking error beyond `error_growth` × its largest level over the first
    /// verify_s of acting, plus `error_floor` (rad), reverts.
    pub error_growth: f64,
    pub error_floor: f64,
    /// How long a reverted joint stays on the baseline (s).
    pub lockout_s: f64,
}

impl Default for GuardConfig {
    fn default() -> Self {
        Self {
            k_o: 25.0,
            window_s: 0.25,
            min_torque: 1.0,
            alpha_min: 0.08,
            confirm_s: 0.2,
            level_s: 20.0,
            level_warmup_s: 3.0,
            over: 0.05,
            comp_max: 10.0,
            torque_limit: [0.0; 2],
            torque_margin: 0.9,
            qd_limit: [0.0; 2],
            qd_margin: 0.95,
            q_min: [0.0; 2],
            q_max: [0.0; 2],
            brake_decel: 20.0,
            verify_s: 2.0,
            shrink: 0.5,
            error_growth: 3.0,
            error_floor: 0.02,
            lockout_s: 5.0,
        }
    }
}

impl GuardConfig {
    /// Every value checked, with the key named: a bad guard must not start.
    pub fn validate(&self) -> Result<(), String> {
        let check = |k: &str, v: f64, ok: bool, what: &str| {
            if v.is_finite() && ok {
                Ok(())
            } else {
                Err(format!("guard.{k} = {v}: must be {what}"))
            }
        };
        let pos = |k: &str, v: f64| check(k, v, v > 0.0, "a finite number > 0");
        let nonneg = |k: &str, v: f64| check(k, v, v >= 0.0, "a finite number ≥ 0");
        let unit = |k: &str, v: f64| check(k, v, v > 0.0 && v <= 1.0, "in (0, 1]");
        pos("k_o", self.k_o)?;
        if self.k_o * DT >= 1.0 {
            return Err(format!(
                "guard.k_o = {}: k_o·Δt must stay below 1",
                self.k_o
            ));
        }
        pos("window_s", self.window_s)?;
        nonneg("min_torque", self.min_torque)?;
        unit("alpha_min", self.alpha_min)?;
        nonneg("confirm_s", self.confirm_s)?;
        pos("level_s", self.level_s)?;
        pos("level_warmup_s", self.level_warmup_s)?;
        nonneg("over", self.over)?;
        if !(self.comp_max.is_finite() && self.comp_max >= 1.0) {
            return Err(format!("guard.comp_max = {}: must be ≥ 1", self.comp_max));
        }
        for j in 0..2 {
            nonneg(&format!("torque_limit[{j}]"), self.torque_limit[j])?;
            nonneg(&format!("qd_limit[{j}]"), self.qd_limit[j])?;
            if !(self.q_min[j].is_finite() && self.q_max[j].is_finite()) {
                return Err(format!("guard.q_min/q_max[{j}] must be finite"));
            }
        }
        unit("torque_margin", self.torque_margin)?;
        unit("qd_margin", self.qd_margin)?;
        pos("brake_decel", self.brake_decel)?;
        pos("verify_s", self.verify_s)?;
        unit("shrink", self.shrink)?;
        if !(self.error_growth.is_finite() && self.error_growth >= 1.0) {
            return Err(format!(
                "guard.error_growth = {}: must be ≥ 1",
                self.error_growth
            ));
        }
        nonneg("error_floor", self.error_floor)?;
        nonneg("lockout_s", self.lockout_s)
    }
}

/// What the monitor lets act on one joint.
#[derive(Debug, Clone, Copy, PartialEq)]
enum JointMode {
    /// The rule asks nothing of this joint.
    Idle,
    /// The rule asks, the monitor refuses (no deficit, no evidence): not latched.
    Vetoed,
    /// Acting since `since`; `e0` is every joint's largest tracking error over the first
    /// verify_s (the reference of the growth check).
    Acting {
        since: f64,
        e0: [f64; 2],
        verified: bool,
    },
    /// Reverted by a failed check: baseline until `until`.
    Locked { until: f64 },
}

/// The supervisor's own α̂ per joint, from its momentum residual.
#[derive(Debug, Clone)]
struct OwnEstimate {
    residual: MomentumResidual,
    prev: Option<StateSample>,
    tau_lag: [f64; 2],
    s_rt: [f64; 2],
    s_tt: [f64; 2],
    s_w: f64,
    /// The healthy level of the fit per joint, and how many ticks have taught it.
    level: [f64; 2],
    level_n: [u64; 2],
}

impl OwnEstimate {
    fn new(k_o: f64, arm: ArmParams) -> Self {
        Self {
            residual: MomentumResidual::new(k_o, arm),
            prev: None,
            tau_lag: [0.0; 2],
            s_rt: [0.0; 2],
            s_tt: [0.0; 2],
            s_w: 0.0,
            level: [0.0; 2],
            level_n: [0; 2],
        }
    }

    /// One tick of the healthy level: a mean over the warm-up, then an exponential average.
    fn learn(&mut self, j: usize, min_torque: f64, warmup: u64, level_s: f64) {
        let Some(raw) = self.raw(j, min_torque) else {
            return;
        };
        self.level_n[j] += 1;
        let w = if self.level_n[j] <= warmup {
            1.0 / self.level_n[j] as f64
        } else {
            DT / level_s
        };
        self.level[j] += (raw - self.level[j]) * w;
    }

    fn observe(&mut self, s: &StateSample, lambda: f64) {
        let consecutive = self
            .prev
            .as_ref()
            .is_some_and(|p| p.header.tick + 1 == s.header.tick);
        let finite =
            s.q.iter()
                .chain(&s.qd)
                .chain(&s.tau_cmd_prev)
                .all(|v| v.is_finite());
        if !finite {
            return;
        }
        if !consecutive {
            self.residual.restart(s);
            self.tau_lag = [0.0; 2];
            self.prev = Some(*s);
            return;
        }
        let prev = self.prev.replace(*s).expect("consecutive implies prev");
        let r = self.residual.update(&prev, s, s.tau_cmd_prev);
        // The residual follows the torque deficit through K_O/(s + K_O); the command is passed
        // through the same lag so that the two line up in time.
        let a = self.residual.k_o * DT;
        self.s_w = lambda * self.s_w + 1.0;
        for j in 0..2 {
            self.tau_lag[j] += (s.tau_cmd_prev[j] - self.tau_lag[j]) * a;
            let t = self.tau_lag[j];
            self.s_rt[j] = lambda * self.s_rt[j] - r[j] * t;
            self.s_tt[j] = lambda * self.s_tt[j] + t * t;
        }
    }

    /// The fit of joint j, or None while the command is too small to say.
    fn raw(&self, j: usize, min_torque: f64) -> Option<f64> {
        if self.s_w <= 0.0 || self.s_tt[j] / self.s_w < min_torque * min_torque {
            return None;
        }
        Some(self.s_rt[j] / self.s_tt[j])
    }

    /// The deficit of joint j above its healthy level; None until the level has been learned
    /// over the warm-up (no healthy reference, no evidence).
    fn alpha(&self, j: usize, min_torque: f64, warmup: u64) -> Option<f64> {
        if self.level_n[j] < warmup {
            return None;
        }
        Some(self.raw(j, min_torque)? - self.level[j])
    }
}

/// The monitor. `filter` takes the rule's per-joint targets (gain factor, compensation factor)
/// for the next tick and returns what may act.
#[derive(Debug, Clone)]
pub struct Guard {
    pub cfg: GuardConfig,
    own: OwnEstimate,
    lambda: f64,
    mode: [JointMode; 2],
    /// Exponentially weighted mean square tracking error per joint (rad²), 0.5 s.
    e2: [f64; 2],
    /// Peak-hold of the baseline torque |τ_cmd / comp| per joint (N·m), 1 s decay.
    base_peak: [f64; 2],
    limits_hit: bool,
    holding: [bool; 2],
    /// Since when the own α̂ of each joint has stayed above alpha_min (not acting yet).
    above_since: [Option<f64>; 2],
    /// Gain and compensation factors in force over the tick observed last.
    k_now: [f64; 2],
    comp_now: [f64; 2],
    log: GuardLog,
}

impl Guard {
    pub fn new(cfg: GuardConfig, arm: ArmParams) -> Self {
        Self {
            cfg,
            own: OwnEstimate::new(cfg.k_o, arm),
            lambda: (-DT / cfg.window_s).exp(),
            mode: [JointMode::Idle; 2],
            e2: [0.0; 2],
            base_peak: [0.0; 2],
            limits_hit: false,
            holding: [false; 2],
            above_since: [None; 2],
            k_now: [1.0; 2],
            comp_now: [1.0; 2],
            log: GuardLog::default(),
        }
    }

    /// The supervisor's own α̂ of joint j (None: not enough command to say).
    pub fn own_alpha(&self, j: usize) -> Option<f64> {
        self.own.alpha(j, self.cfg.min_torque, self.warmup_ticks())
    }

    fn warmup_ticks(&self) -> u64 {
        (self.cfg.level_warmup_s / DT).round() as u64
    }

    /// Events since the last drain, oldest first; the log is emptied.
    pub fn drain(&mut self, f: impl FnMut(&GuardEvent)) {
        self.log.drain(f);
    }

    /// Events lost because the log was full between two drains.
    pub fn dropped_events(&self) -> u64 {
        self.log.dropped
    }

    /// Updates the monitor's view with state k and torque k (None if it did not arrive);
    /// `k_now` and `comp_now` are the gain and compensation factors in force over tick k;
    /// `healthy` says whether the healthy levels may learn from this tick (no alarm up, no
    /// target asked for).
    pub fn observe(
        &mut self,
        s: &StateSample,
        torque: Option<&TorqueSample>,
        (k_now, comp_now): ([f64; 2], [f64; 2]),
        healthy: bool,
    ) {
        self.k_now = k_now;
        self.comp_now = comp_now;
        self.own.observe(s, self.lambda);
        if healthy {
            let warmup = self.warmup_ticks();
            for j in 0..2 {
                self.own
                    .learn(j, self.cfg.min_torque, warmup, self.cfg.level_s);
            }
        }
        let a = 1.0 - (-DT / 0.5f64).exp();
        let decay = (-DT / 1.0f64).exp();
        for (j, c) in comp_now.iter().enumerate() {
            if let Some(tq) = torque {
                let e = tq.q_ref[j] - s.q[j];
                if e.is_finite() {
                    self.e2[j] += (e * e - self.e2[j]) * a;
                }
                let base = (tq.tau[j] / c.max(1.0)).abs();
                if base.is_finite() {
                    self.base_peak[j] = (self.base_peak[j] * decay).max(base);
                }
            }
        }
        self.limits_hit = self.near_limits(s);
    }

    fn near_limits(&self, s: &StateSample) -> bool {
        let c = &self.cfg;
        (0..2).any(|j| {
            let (q, qd) = (s.q[j], s.qd[j]);
            let fast = c.qd_limit[j] > 0.0 && qd.abs() > c.qd_margin * c.qd_limit[j];
            let stop = q + qd * qd.abs() / (2.0 * c.brake_decel);
            let walls = c.q_min[j] < c.q_max[j] && !(c.q_min[j]..=c.q_max[j]).contains(&stop);
            fast || walls
        })
    }

    /// The share of the rule's targets that may act at time t: `k` are gain factors, `comp`
    /// compensation factors, both 1 for the baseline.
    pub fn filter(
        &mut self,
        tick: u64,
        t: f64,
        k: [f64; 2],
        comp: [f64; 2],
    ) -> ([f64; 2], [f64; 2]) {
        let mut out_k = [1.0; 2];
        let mut out_c = [1.0; 2];
        let e_rms = [self.e2[0].sqrt(), self.e2[1].sqrt()];
        for j in 0..2 {
            let wants = k[j] > 1.0 || comp[j] > 1.0;
            let mode = self.mode[j];
            if let JointMode::Locked { until } = mode {
                if t < until {
                    continue;
                }
                self.mode[j] = JointMode::Idle;
            }
            if !wants {
                if matches!(self.mode[j], JointMode::Acting { .. } | JointMode::Vetoed) {
                    self.event(tick, t, j, Verdict::Released, Reason::RuleReleased, 1.0);
                }
                self.mode[j] = JointMode::Idle;
                continue;
            }

            let own = self.own_alpha(j);
            let threshold = if matches!(self.mode[j], JointMode::Acting { .. }) {
                0.5 * self.cfg.alpha_min
            } else {
                self.cfg.alpha_min
            };
            let acting = matches!(self.mode[j], JointMode::Acting { .. });
            let above = own.filter(|a| *a >= threshold);
            if above.is_some() && !acting {
                self.above_since[j].get_or_insert(t);
            } else if above.is_none() {
                self.above_since[j] = None;
            }
            // A deficit must last `confirm_s` before it lets a rule act: the healthy estimate
            // crosses alpha_min now and then, briefly.
            let confirmed =
                acting || self.above_since[j].is_some_and(|t0| t - t0 >= self.cfg.confirm_s - 1e-9);
            let Some(own) = above.filter(|_| confirmed) else {
                if !matches!(self.mode[j], JointMode::Vetoed) {
                    let v = own.unwrap_or(f64::NAN);
                    self.event(tick, t, j, Verdict::Vetoed, Reason::NoDeficit, v);
                }
                // A veto of a joint that was acting is a revert to the baseline, not a lockout:
                // the evidence may come back.
                self.mode[j] = JointMode::Vetoed;
                continue;
            };
            let own = own.min(0.99);
            // The band: what the joint delivers by the supervisor's estimate, comp·(1 − α̂_own),
            // stays within ±over of what the baseline asked for; then the drive's limit and
            // comp_max bound it from above.
            let over = self.cfg.over;
            let mut c_hi = ((1.0 + over) / (1.0 - own)).min(self.cfg.comp_max);
            let limit = self.cfg.torque_limit[j];
            if limit > 0.0 && self.base_peak[j] > 0.0 {
                c_hi = c_hi.min((self.cfg.torque_margin * limit / self.base_peak[j]).max(1.0));
            }
            let c_lo = ((1.0 - over) / (1.0 - own)).clamp(1.0, c_hi);
            // A gain schedule is only capped: gains the rule did not ask for are no safer
            // direction than the rule's own (stiffer loops on a joint near its torque limit).
            let kj = k[j].min(1.0 + own + over).max(1.0);
            let cj = if comp[j] > 1.0 {
                comp[j].clamp(c_lo, c_hi)
            } else {
                1.0
            };
            let deficit = 1.0 - cj * (1.0 - own);
            match self.mode[j] {
                JointMode::Acting {
                    since,
                    mut e0,
                    verified,
                } => {
                    // Over the first verify_s the fault's own transient sets each joint's
                    // reference level; from then on an error beyond error_growth times it is the
                    // rule's doing.
                    if t - since < self.cfg.verify_s {
                        for i in 0..2 {
                            e0[i] = e0[i].max(e_rms[i]);
                        }
                        self.mode[j] = JointMode::Acting {
                            since,
                            e0,
                            verified,
                        };
                    } else if let Some(i) = (0..2)
                        .find(|&i| e_rms[i] > self.cfg.error_growth * e0[i] + self.cfg.error_floor)
                    {
                        self.revert(tick, t, j, Reason::ErrorGrew(i as u8), e_rms[i]);
                        continue;
                    }
                    if !verified && t - since >= self.cfg.verify_s {
                        // Without compensation the deficit would be α̂_own now: the one in
                        // force must have taken `shrink` of it away.
                        if deficit > (1.0 - self.cfg.shrink) * own + 0.02 {
                            self.revert(tick, t, j, Reason::DeficitStayed, deficit);
                            continue;
                        }
                        self.mode[j] = JointMode::Acting {
                            since,
                            e0,
                            verified: true,
                        };
                    }
                }
                _ => {
                    self.mode[j] = JointMode::Acting {
                        since: t,
                        e0: e_rms,
                        verified: false,
                    };
                    let capped = (cj - comp[j]).abs() > 1e-9 || (kj - k[j]).abs() > 1e-9;
                    let reason = if capped {
                        Reason::Capped
                    } else {
                        Reason::Plausible
                    };
                    self.event(tick, t, j, Verdict::Allowed, reason, own);
                }
            }
            // Near a limit nothing may grow: what is in force is held (the baseline alone is no
            // safer there; braking is the plant's safe state).
            if self.limits_hit && (kj > self.k_now[j] + 1e-12 || cj > self.comp_now[j] + 1e-12) {
                if !self.holding[j] {
                    self.event(tick, t, j, Verdict::Held, Reason::NearLimit, cj);
                }
                self.holding[j] = true;
                out_k[j] = kj.min(self.k_now[j]);
                out_c[j] = cj.min(self.comp_now[j]);
                continue;
            }
            self.holding[j] = false;
            out_k[j] = kj;
            out_c[j] = cj;
        }
        (out_k, out_c)
    }

    fn revert(&mut self, tick: u64, t: f64, j: usize, why: Reason, value: f64) {
        if matches!(self.mode[j], JointMode::Locked { .. }) {
            return;
        }
        self.mode[j] = JointMode::Locked {
            until: t + self.cfg.lockout_s,
        };
        self.event(tick, t, j, Verdict::Reverted, why, value);
    }

    fn event(&mut self, tick: u64, t: f64, j: usize, verdict: Verdict, reason: Reason, value: f64) {
        self.log.push(GuardEvent {
            tick,
            t,
            joint: j as u8 + 1,
            verdict,
            reason,
            value,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::guard_log::GuardLog;

    #[test]
    fn every_bad_setting_is_refused_with_its_key() {
        assert_eq!(GuardConfig::default().validate(), Ok(()));
        type Spoil = fn(&mut GuardConfig);
        let bad: [(&str, Spoil); 8] = [
            ("guard.k_o", |g| g.k_o = 200.0),
            ("guard.window_s", |g| g.window_s = 0.0),
            ("guard.alpha_min", |g| g.alpha_min = f64::NAN),
            ("guard.comp_max", |g| g.comp_max = 0.5),
            ("guard.torque_limit[1]", |g| g.torque_limit[1] = -1.0),
            ("guard.shrink", |g| g.shrink = 1.5),
            ("guard.error_growth", |g| g.error_growth = 0.9),
            ("guard.confirm_s", |g| g.confirm_s = -0.1),
        ];
        for (key, spoil) in bad {
            let mut g = GuardConfig::default();
            spoil(&mut g);
            let e = g.validate().unwrap_err();
            assert!(e.starts_with(key), "{key}: {e}");
        }
    }

    #[test]
    fn verdict_names_are_the_serialized_ones() {
        use Verdict::*;
        for v in [Allowed, Vetoed, Reverted, Held, Released] {
            let json = serde_json::to_value(v).unwrap();
            assert_eq!(json.as_str(), Some(v.name()));
        }
    }

    #[test]
    fn unknown_keys_are_refused() {
        let e = toml::from_str::<GuardConfig>("alpha_minn = 0.1").unwrap_err();
        assert!(e.to_string().contains("alpha_minn"), "{e}");
        let g: GuardConfig = toml::from_str("alpha_min = 0.1").unwrap();
        assert_eq!((g.alpha_min, g.over), (0.1, GuardConfig::default().over));
    }

    #[test]
    fn a_full_log_counts_what_it_drops_and_a_drain_empties_it() {
        let mut log = GuardLog::default();
        let e = GuardEvent {
            tick: 1,
            t: 0.01,
            joint: 1,
            verdict: Verdict::Vetoed,
            reason: Reason::NoDeficit,
            value: 0.0,
        };
        for _ in 0..70 {
            log.push(e);
        }
        assert_eq!(log.dropped, 6);
        let mut n = 0;
        log.drain(|_| n += 1);
        assert_eq!(n, 64);
        log.drain(|_| n += 1);
        assert_eq!(n, 64);
    }

    #[test]
    fn without_a_learned_healthy_level_nothing_may_act() {
        // No state observed: no estimate, so a rule's target is vetoed, not passed through.
        let mut g = Guard::new(GuardConfig::default(), ArmParams::default());
        let (k, c) = g.filter(0, 0.0, [1.5, 1.0], [2.0, 1.0]);
        assert_eq!((k, c), ([1.0; 2], [1.0; 2]));
        let mut verdicts = vec![];
        g.drain(|e| verdicts.push((e.joint, e.verdict, e.reason)));
        assert_eq!(verdicts, [(1, Verdict::Vetoed, Reason::NoDeficit)]);
    }
}
