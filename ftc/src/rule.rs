//! Fault-tolerant control: what the supervisor does each tick with the active fdi's output.
//!
//! - `none`: the start-up gains throughout.
//! - `gs-sudden`: eq. (5), K_update = K·(1 + FTC_ratio) with FTC_ratio = f̂/τ = α̂ of the isolated
//!   joint, applied to that joint's Kp, Ki and Kv at once when it is isolated.
//! - `gs`: eq. (5) reached by eq. (9)'s exponential from the detection time,
//!   K(t) = K + K·ratio·(1 − e^{−(t − t_det)}), capped at K_update.
//! - `gs-iso`: the same ramp started from the isolation time t_iso instead. With M-ANFIS,
//!   isolation comes 4 s after detection, when 98 % of a ramp from detection has passed, so `gs`
//!   is `gs-sudden` in practice; from isolation the ramp is what eq. (9) describes.
//! - `comp`: compensates the estimated torque loss, τ_j ← τ_j / (1 − α̂_j), ramped in with a
//!   first-order ramp (time constant `ramp_s`) from the isolation time so the switch adds no peak.
//!
//! Updates happen once after isolation (the paper's finding), or every `period_s` seconds with
//! the newest α̂ if a period is set. When the fdi drops its alarm (a cleared fault) the rule ramps
//! back to the start-up gains. The scenario's fault commands are emitted here too, ahead of their
//! start time, so that in every clock the plant has them before the tick they start in.

use crate::guard::{Guard, GuardConfig};
use crate::guard_log::GuardEvent;
use crate::retarget::MultiTarget;
use crate::scenario::FaultSpec;
use controller::Gains;
use ipc_types::{FaultCommand, FdiSample, GainsSample, Header, StateSample, TorqueSample, DT};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum FtcRule {
    None,
    GsSudden,
    Gs,
    GsIso,
    #[default]
    Comp,
}

impl FtcRule {
    pub const ALL: [FtcRule; 5] = [
        FtcRule::None,
        FtcRule::GsSudden,
        FtcRule::Gs,
        FtcRule::GsIso,
        FtcRule::Comp,
    ];

    pub fn name(self) -> &'static str {
        match self {
            FtcRule::None => "none",
            FtcRule::GsSudden => "gs-sudden",
            FtcRule::Gs => "gs",
            FtcRule::GsIso => "gs-iso",
            FtcRule::Comp => "comp",
        }
    }

    pub fn parse(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| format!("unknown FTC rule '{s}' (none, gs-sudden, gs, gs-iso, comp)"))
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FtcConfig {
    pub rule: FtcRule,
    pub base: Gains,
    /// Time constant of the compensation ramp and of the return to base gains (s).
    pub ramp_s: f64,
    /// Re-apply the rule with the newest α̂ every this many seconds (None: once, as the paper).
    pub period_s: Option<f64>,
    /// Largest α̂ the rules act on; a larger estimate is clipped (1/(1 − α̂) grows without bound).
    pub alpha_max: f64,
    /// The safety monitor between the fdi and the gains (`crate::guard`); with it, targets are
    /// per joint and re-targeted (`crate::retarget`). None: the paper's rule as it was.
    #[serde(default)]
    pub guard: Option<GuardConfig>,
    /// Per-joint targets that follow the fdi (`crate::retarget`) without a guard: the oracle
    /// FTC of the benchmark, and a rule under study. The guard implies it.
    #[serde(default)]
    pub retarget: bool,
}

impl FtcConfig {
    /// The compensation ramp's time constant unless set (s): made for M-ANFIS's 4 s isolation.
    pub const DEFAULT_RAMP_S: f64 = 1.0;

    pub fn new(rule: FtcRule, base: Gains) -> Self {
        Self {
            rule,
            base,
            ramp_s: Self::DEFAULT_RAMP_S,
            period_s: None,
            alpha_max: 0.9,
            guard: None,
            retarget: false,
        }
    }
}

/// How far ahead of their start time fault commands are sent (s): a command that arrives a few
/// ticks early is harmless, since the plant switches exactly at T.
pub const FAULT_LEAD_S: f64 = 0.1;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Healthy,
    Detected {
        t_det: f64,
    },
    Isolated {
        joint: usize,
        alpha: f64,
        t_det: f64,
        t_iso: f64,
        t_update: f64,
    },
}

/// The per-tick FTC decision, pure: the multiprocess supervisor and the in-process loop both
/// drive this same state machine.
#[derive(Debug, Clone)]
pub struct FtcSupervisor {
    pub cfg: FtcConfig,
    faults: Vec<FaultSpec>,
    next_fault: usize,
    fault_seq: u64,
    phase: Phase,
    /// Gain and compensation factors currently published (1 = base).
    k_factor: [f64; 2],
    comp: [f64; 2],
    last: GainsSample,
    /// False right after an fdi swap: the new fdi has seen no fault yet, so its "no alarm" does
    /// not mean the fault cleared. It becomes true with the new fdi's first alarm.
    trust_clear: bool,
    guard: Option<Guard>,
    multi: MultiTarget,
}

impl FtcSupervisor {
    pub fn new(cfg: FtcConfig, mut faults: Vec<FaultSpec>) -> Self {
        faults.sort_by(|a, b| a.time.total_cmp(&b.time));
        let last = GainsSample {
            header: Header::new(0, 0),
            seq: 0,
            effective_tick: 0,
            kp: cfg.base.kp,
            ki: cfg.base.ki,
            kv: cfg.base.kv,
            comp: [1.0; 2],
            fdi_stamp_ns: 0,
        };
        Self {
            cfg,
            faults,
            next_fault: 0,
            fault_seq: 0,
            phase: Phase::Healthy,
            k_factor: [1.0; 2],
            comp: [1.0; 2],
            last,
            trust_clear: true,
            guard: cfg.guard.map(|g| Guard::new(g, arm::ArmParams::default())),
            multi: MultiTarget::default(),
        }
    }

    /// The selected fdi changed: keep the compensation in force until the new fdi speaks about
    /// the fault itself (a fault already compensated stays compensated across the swap).
    pub fn fdi_swapped(&mut self) {
        self.trust_clear = matches!(self.phase, Phase::Healthy);
        self.multi.fdi_swapped();
    }

    /// The safety monitor, when one is configured.
    pub fn guard(&self) -> Option<&Guard> {
        self.guard.as_ref()
    }

    /// The monitor's decisions since the last call (none without a monitor).
    pub fn drain_guard_events(&mut self, f: impl FnMut(&GuardEvent)) {
        if let Some(g) = self.guard.as_mut() {
            g.drain(f);
        }
    }

    /// Fault commands due to be sent at time t (start time within [`FAULT_LEAD_S`]).
    pub fn due_faults(&mut self, t: f64, mut emit: impl FnMut(FaultCommand)) {
        while let Some(f) = self.faults.get(self.next_fault) {
            if f.time > t + FAULT_LEAD_S + 1e-9 {
                break;
            }
            self.fault_seq += 1;
            emit(FaultCommand {
                header: Header::new((t / DT).round() as u64, 0),
                joint: f.joint,
                family: f.family.code(),
                alpha: f.alpha,
                start_time: f.time,
                seq: self.fault_seq,
                ramp_s: f.ramp_s,
                period_s: f.period_s,
                duty: f.duty,
            });
            self.next_fault += 1;
        }
    }

    /// The gains for tick k + 1, given state k, torque k (None if it did not arrive) and the
    /// active fdi's output for tick k (None when no fdi answered).
    pub fn on_tick(
        &mut self,
        s: &StateSample,
        torque: Option<&TorqueSample>,
        fdi: Option<&FdiSample>,
    ) -> GainsSample {
        let t = s.t;
        let (k_target, comp_target) = if self.guard.is_none() && !self.cfg.retarget {
            self.update_phase(t, fdi);
            self.targets(t)
        } else {
            let c = &self.cfg;
            self.multi.update(t, fdi, c.period_s, c.alpha_max);
            let (k, comp) = self.multi.targets(c.rule, t);
            match self.guard.as_mut() {
                Some(g) => {
                    let asked = k.iter().chain(&comp).any(|&x| x > 1.0);
                    let alarm = fdi.is_some_and(|f| f.valid == 1 && f.alarm == 1);
                    g.observe(s, torque, (self.k_factor, self.comp), !asked && !alarm);
                    g.filter(s.header.tick, t, k, comp)
                }
                None => (k, comp),
            }
        };
        let a = 1.0 - (-DT / self.cfg.ramp_s.max(1e-6)).exp();
        for j in 0..2 {
            match self.cfg.rule {
                // eq. (9) sets the gain factor itself; only the way back is a ramp.
                FtcRule::Gs | FtcRule::GsIso | FtcRule::GsSudden if k_target[j] > 1.0 => {
                    self.k_factor[j] = k_target[j]
                }
                _ => self.k_factor[j] += (k_target[j] - self.k_factor[j]) * a,
            }
            self.comp[j] += (comp_target[j] - self.comp[j]) * a;
            // Settle exactly on the target once within 1e-9, so that seq stops changing.
            if (self.k_factor[j] - k_target[j]).abs() < 1e-9 {
                self.k_factor[j] = k_target[j];
            }
            if (self.comp[j] - comp_target[j]).abs() < 1e-9 {
                self.comp[j] = comp_target[j];
            }
            self.comp[j] = self.comp[j].max(1.0);
        }
        let b = &self.cfg.base;
        let kf = self.k_factor;
        let next = GainsSample {
            header: Header::new(s.header.tick, 0),
            seq: self.last.seq,
            effective_tick: s.header.tick + 1,
            kp: [b.kp[0] * kf[0], b.kp[1] * kf[1]],
            ki: [b.ki[0] * kf[0], b.ki[1] * kf[1]],
            kv: [b.kv[0] * kf[0], b.kv[1] * kf[1]],
            comp: self.comp,
            fdi_stamp_ns: self.last.fdi_stamp_ns,
        };
        let changed = next.kp != self.last.kp
            || next.ki != self.last.ki
            || next.kv != self.last.kv
            || next.comp != self.last.comp;
        let mut out = next;
        if changed {
            out.seq = self.last.seq + 1;
            out.fdi_stamp_ns = fdi.map(|f| f.header.stamp_ns).unwrap_or(0);
        }
        self.last = out;
        out
    }

    /// The joint isolated and the α̂ acted on, if any.
    pub fn isolation(&self) -> Option<(u32, f64)> {
        if self.guard.is_some() || self.cfg.retarget {
            return self.multi.isolation();
        }
        match self.phase {
            Phase::Isolated { joint, alpha, .. } => Some((joint as u32 + 1, alpha)),
            _ => None,
        }
    }

    fn update_phase(&mut self, t: f64, fdi: Option<&FdiSample>) {
        let Some(f) = fdi.filter(|f| f.valid == 1) else {
            return;
        };
        let t_det_of = |f: &FdiSample| {
            if f.detection_tick == ipc_types::NO_TICK {
                t
            } else {
                f.detection_tick as f64 * DT
            }
        };
        if f.alarm == 0 {
            if self.trust_clear {
                // Cleared fault: ramp back to base (see targets()).
                self.phase = Phase::Healthy;
            }
            return;
        }
        if !self.trust_clear {
            // The new fdi confirms a fault: from here on its word counts, but the rule already
            // in force stays (no second update from a fresh isolation of the same fault).
            self.trust_clear = true;
            if matches!(self.phase, Phase::Isolated { .. }) {
                return;
            }
        }
        match self.phase {
            Phase::Healthy => {
                self.phase = Phase::Detected { t_det: t_det_of(f) };
                self.try_isolate(t, f);
            }
            Phase::Detected { .. } => self.try_isolate(t, f),
            Phase::Isolated {
                joint,
                t_det,
                t_iso,
                t_update,
                ..
            } => {
                if let Some(p) = self.cfg.period_s {
                    if t - t_update >= p - 1e-9 && f.isolated_joint as usize == joint + 1 {
                        self.phase = Phase::Isolated {
                            joint,
                            alpha: f.alpha_hat[joint].clamp(0.0, self.cfg.alpha_max),
                            t_det,
                            t_iso,
                            t_update: t,
                        };
                    }
                }
            }
        }
    }

    fn try_isolate(&mut self, t: f64, f: &FdiSample) {
        let Phase::Detected { t_det } = self.phase else {
            return;
        };
        if f.isolated_joint == 0 {
            return;
        }
        let joint = f.isolated_joint as usize - 1;
        self.phase = Phase::Isolated {
            joint,
            alpha: f.alpha_hat[joint].clamp(0.0, self.cfg.alpha_max),
            t_det,
            t_iso: t,
            t_update: t,
        };
    }

    fn targets(&self, t: f64) -> ([f64; 2], [f64; 2]) {
        let mut k = [1.0; 2];
        let mut comp = [1.0; 2];
        if let Phase::Isolated {
            joint,
            alpha,
            t_det,
            t_iso,
            ..
        } = self.phase
        {
            match self.cfg.rule {
                FtcRule::None => {}
                FtcRule::GsSudden => k[joint] = 1.0 + alpha,
                FtcRule::Gs | FtcRule::GsIso => {
                    let t0 = if self.cfg.rule == FtcRule::Gs {
                        t_det
                    } else {
                        t_iso
                    };
                    let ramp = 1.0 + alpha * (1.0 - (-(t - t0)).exp());
                    k[joint] = ramp.min(1.0 + alpha);
                }
                FtcRule::Comp => comp[joint] = 1.0 / (1.0 - alpha),
            }
        }
        (k, comp)
    }
}

#[cfg(test)]
#[path = "rule_tests.rs"]
mod tests;
