//! Latency and jitter histograms (HDR, ns resolution, 3 significant digits) and `report.json`.

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Percentiles of one measured quantity, in microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
    pub count: u64,
}

/// An HDR histogram of nanosecond values reported in µs.
pub struct Hist(Histogram<u64>);

impl Default for Hist {
    fn default() -> Self {
        // 1 ns .. 100 s: anything longer is a hang, recorded at the top.
        Self(Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("static bounds"))
    }
}

impl Hist {
    #[inline]
    pub fn record_ns(&mut self, ns: u64) {
        self.0.saturating_record(ns.max(1));
    }

    pub fn percentiles(&self) -> Percentiles {
        let h = &self.0;
        if h.is_empty() {
            return Percentiles::default();
        }
        let us = |v: u64| v as f64 / 1000.0;
        Percentiles {
            p50: us(h.value_at_quantile(0.50)),
            p99: us(h.value_at_quantile(0.99)),
            p999: us(h.value_at_quantile(0.999)),
            max: us(h.max()),
            count: h.len(),
        }
    }

    pub fn merge(&mut self, other: &Hist) {
        let _ = self.0.add(&other.0);
    }
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Latency {
    /// Plant's publish of state k → its receipt of torque k (the stack's round trip).
    pub state_to_torque: Percentiles,
    /// Plant's publish of state k → the active fdi's publish of its output k.
    pub state_to_fdi: Percentiles,
    /// The fdi output that caused a gain change → the first torque computed with those gains.
    pub fdi_to_gains: Percentiles,
    /// The fault's tick deadline → the first torque with gains reacting to it (whole FTC path).
    #[serde(default)]
    pub fault_to_gains_ms: Option<f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SwapRecord {
    pub tick: u64,
    pub from: String,
    pub to: String,
    /// Spawn of the candidate → the switch of the selection.
    pub duration_ms: f64,
    /// Ticks in which the supervisor had no output of the selected fdi during the swap.
    pub gap_ticks: u64,
}

/// One quantity's percentiles inside fdi swap windows and outside them, in the same run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct InsideOutside {
    pub inside: Percentiles,
    pub outside: Percentiles,
}

/// What fdi swaps cost the tick: a swap window runs from a candidate's spawn to
/// `after_s` after its switch (or its refusal), where the retired fdi exits. Ticks of the first
/// second (start-up) are in neither.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SwapWindows {
    pub after_s: f64,
    pub tick_jitter_us: InsideOutside,
    pub state_to_torque_us: InsideOutside,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SwapRefusal {
    pub tick: u64,
    pub to: String,
    pub reason: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FaultRecord {
    pub tick: u64,
    pub joint: u32,
    pub alpha: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Detection {
    /// Tick at which the fdi raised its alarm.
    pub tick: u64,
    /// Isolated joint (1 or 2; 0 = not isolated before the end or before the alarm dropped).
    pub joint: u32,
    pub alpha_hat: f64,
    /// Tick at which the joint was isolated (absent if never).
    pub isolation_tick: Option<u64>,
    /// The fdi variant that made the detection.
    pub fdi: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Restart {
    pub tick: u64,
    pub process: String,
    pub reason: String,
    /// Death noticed → the restarted process's first answer reached the supervisor.
    pub recovery_ms: Option<f64>,
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct Tracking {
    /// RMS of q_ref − q over both joints from 5 s to the first fault (or the end).
    pub before_fault: Option<f64>,
    /// RMS from the first fault to the end.
    pub after_fault: Option<f64>,
    /// Largest |q_ref − q| after the first fault.
    pub peak_after_fault: Option<f64>,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ProcessStats {
    pub pid: Vec<u32>,
    /// CPU time over wall time while it ran, in % of one core.
    pub cpu_pct: f64,
    pub rss_kb_first: u64,
    pub rss_kb_last: u64,
    pub rss_kb_max: u64,
    /// Per-tick compute time as the process reported it in its samples.
    pub compute_us: Percentiles,
    /// (seconds since start, cpu %, rss kB) once per second.
    pub samples: Vec<(f64, f64, u64)>,
}

/// One decision of the FTC safety monitor (docs/FTC.md, "The safety layer").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GuardRecord {
    pub tick: u64,
    pub t: f64,
    pub joint: u32,
    /// allowed, vetoed, held, reverted or released.
    pub verdict: String,
    /// A stable code: plausible, capped, no-deficit, deficit-stayed, error-grew, near-limit,
    /// released.
    pub reason: String,
    pub detail: String,
    /// The figure behind it (own α̂, deficit, or tracking error in rad).
    pub value: f64,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Report {
    pub ticks: u64,
    pub deadline_misses: u64,
    pub lost_samples: u64,
    pub tick_jitter_us: Percentiles,
    pub latency_us: Latency,
    pub fdi_swaps: Vec<SwapRecord>,
    #[serde(default)]
    pub fdi_swap_refusals: Vec<SwapRefusal>,
    /// Present when the run began a swap.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub swap_windows: Option<SwapWindows>,
    pub faults: Vec<FaultRecord>,
    pub detections: Vec<Detection>,
    pub restarts: Vec<Restart>,
    /// The FTC safety monitor's decisions (empty without a monitor).
    #[serde(default)]
    pub guard_events: Vec<GuardRecord>,
    pub tracking_rms_rad: Tracking,
    pub clock: String,
    pub duration_s: f64,
    pub seed: u64,
    pub ftc: String,
    pub rt: bool,
    pub namespace: String,
    /// Ticks without an output of the selected fdi at the supervisor.
    pub fdi_missing_ticks: u64,
    /// Samples refused by the supervisor's validation (NaN, other layout, out of order).
    pub rejected_samples: u64,
    pub processes: BTreeMap<String, ProcessStats>,
    /// Why the run ended: "duration", "signal", or an error.
    pub ended_by: String,
    pub wall_s: f64,
}
