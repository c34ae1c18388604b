//! Joint sensing of the realistic profile: an absolute encoder per joint and the drive's
//! velocity estimate from it.
//!
//! Each reading is the true angle plus white Gaussian noise (σ = `noise_rad`), quantized to the
//! encoder's count (LSB = 2π / `counts_per_rev`): the noise stands for the interpolation jitter of
//! the read head, which comes before the digital count. The joint velocity is not measured: like a
//! servo drive, the plant differentiates successive readings and low-passes the result,
//!
//!   v_raw[n] = (θ[n] − θ[n−1]) / h,   v[n] = v[n−1] + a·(v_raw[n] − v[n−1]),
//!   a = 1 − exp(−2π·f_c·h),
//!
//! at every integration sub-step (h = 1 ms at the default 10 sub-steps, i.e. a 1 kHz drive loop),
//! so the estimate is first order with bandwidth f_c. Behind a velocity ramp it lags by exactly
//! h/2 (the backward difference) + h·(1 − a)/a (the filter), ≈ 1/(2π·f_c) for f_c ≪ 1/h; at
//! f_c = 50 Hz that is 3.21 ms, a third of a control tick. A 50 Hz cutoff is the Nyquist
//! frequency of the 100 Hz controller: it removes most of the difference noise (which grows as
//! 1/h) while adding less than a tick of lag. The published state carries the last reading and
//! the estimate at the tick.

use crate::noise::{stream, Gauss};
use serde::{Deserialize, Serialize};

/// The joint encoders (both joints alike).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EncoderSpec {
    /// Counts per joint revolution of the absolute encoder on the joint output (0 = no
    /// quantization).
    pub counts_per_rev: u64,
    /// σ of the white noise on each reading, before quantization (rad; 0 = none).
    pub noise_rad: f64,
    /// Bandwidth of the velocity estimate (Hz); 0 = the true velocity is published (ideal).
    pub velocity_cutoff_hz: f64,
}

impl Default for EncoderSpec {
    /// Off: the true state is published.
    fn default() -> Self {
        Self {
            counts_per_rev: 0,
            noise_rad: 0.0,
            velocity_cutoff_hz: 0.0,
        }
    }
}

impl EncoderSpec {
    /// An 18-bit absolute encoder on the joint output (262 144 counts/rev, LSB 24.0 µrad), the
    /// output-side resolution a harmonic-drive joint-module vendor gives for its dual-encoder
    /// modules (see docs/PLANT-PROFILES.md for the source and what is typical rather than
    /// datasheet), σ = 50 µrad (≈ 2 LSB) of read-head jitter, and a 50 Hz velocity estimate.
    pub fn realistic() -> Self {
        Self {
            counts_per_rev: 1 << 18,
            noise_rad: 5e-5,
            velocity_cutoff_hz: 50.0,
        }
    }

    pub fn is_off(&self) -> bool {
        self.counts_per_rev == 0 && self.noise_rad == 0.0 && self.velocity_cutoff_hz == 0.0
    }

    /// One count (rad); 0 without quantization.
    pub fn lsb(&self) -> f64 {
        if self.counts_per_rev == 0 {
            0.0
        } else {
            std::f64::consts::TAU / self.counts_per_rev as f64
        }
    }
}

/// Coefficient a of the velocity low-pass at sub-step h for cutoff f_c.
pub fn filter_coefficient(cutoff_hz: f64, h: f64) -> f64 {
    1.0 - (-std::f64::consts::TAU * cutoff_hz * h).exp()
}

/// Steady-state lag of the velocity estimate behind a velocity ramp (s).
pub fn ramp_lag_s(cutoff_hz: f64, h: f64) -> f64 {
    let a = filter_coefficient(cutoff_hz, h);
    h / 2.0 + h * (1.0 - a) / a
}

/// The encoders and the velocity estimate of both joints, sampled once per sub-step.
#[derive(Debug, Clone)]
pub struct Encoder {
    lsb: f64,
    noise: f64,
    /// Filter coefficient; 0 = the true velocity is passed through.
    a: f64,
    h: f64,
    gauss: Gauss,
    reading: [f64; 2],
    velocity: [f64; 2],
}

impl Encoder {
    /// Encoders sampled every `h` seconds, first read at the state (q, q̇); the velocity estimate
    /// starts at q̇ (the drive knows the arm is at rest at start-up).
    pub fn new(spec: &EncoderSpec, seed: u64, h: f64, q: [f64; 2], qd: [f64; 2]) -> Self {
        let mut e = Self {
            lsb: spec.lsb(),
            noise: spec.noise_rad,
            a: if spec.velocity_cutoff_hz > 0.0 {
                filter_coefficient(spec.velocity_cutoff_hz, h)
            } else {
                0.0
            },
            h,
            gauss: Gauss::new(seed, stream::ENCODER),
            reading: [0.0; 2],
            velocity: [0.0; 2],
        };
        e.reset(q, qd);
        e
    }

    /// Restarts the readings and the estimate at (q, q̇).
    pub fn reset(&mut self, q: [f64; 2], qd: [f64; 2]) {
        self.reading = [self.read(q[0]), self.read(q[1])];
        self.velocity = qd;
    }

    /// One encoder reading of a joint at angle `q`.
    #[inline]
    pub fn read(&mut self, q: f64) -> f64 {
        let x = if self.noise > 0.0 {
            q + self.noise * self.gauss.sample()
        } else {
            q
        };
        if self.lsb > 0.0 {
            (x / self.lsb).round() * self.lsb
        } else {
            x
        }
    }

    /// Samples both joints at the end of a sub-step (true q, q̇ there).
    #[inline]
    pub fn sample(&mut self, q: [f64; 2], qd: [f64; 2]) {
        for j in 0..2 {
            let r = self.read(q[j]);
            if self.a > 0.0 {
                let raw = (r - self.reading[j]) / self.h;
                self.velocity[j] += self.a * (raw - self.velocity[j]);
            } else {
                self.velocity[j] = qd[j];
            }
            self.reading[j] = r;
        }
    }

    /// The latest readings (rad).
    pub fn position(&self) -> [f64; 2] {
        self.reading
    }

    /// The velocity estimate (rad/s).
    pub fn velocity(&self) -> [f64; 2] {
        self.velocity
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: f64 = 1e-3;

    fn std_of(e: &[f64]) -> (f64, f64) {
        let n = e.len() as f64;
        let mean = e.iter().sum::<f64>() / n;
        let var = e.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
        (mean, var.sqrt())
    }

    /// Errors of `n` readings of an angle sweeping many counts at an irrational step.
    fn reading_errors(spec: EncoderSpec, n: usize) -> Vec<f64> {
        let mut e = Encoder::new(&spec, 11, H, [0.0; 2], [0.0; 2]);
        (0..n)
            .map(|i| {
                let q = 0.3 + i as f64 * 1.234_567_9e-5 * std::f64::consts::SQRT_2;
                e.read(q) - q
            })
            .collect()
    }

    #[test]
    fn quantization_error_is_within_half_a_count_and_uniform() {
        let spec = EncoderSpec {
            counts_per_rev: 1 << 18,
            ..Default::default()
        };
        let lsb = spec.lsb();
        assert!((lsb - 2.3968e-5).abs() < 1e-9, "LSB {lsb}");
        let err = reading_errors(spec, 200_000);
        let worst = err.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(worst <= lsb / 2.0 * (1.0 + 1e-9), "worst {worst} vs LSB/2");
        // And it really uses the whole ±LSB/2 band: uniform, σ = LSB/√12.
        assert!(worst > 0.49 * lsb);
        let (mean, sd) = std_of(&err);
        assert!(mean.abs() < 0.01 * lsb, "mean {mean}");
        let uniform = lsb / 12f64.sqrt();
        assert!((sd / uniform - 1.0).abs() < 0.02, "σ {sd} vs {uniform}");
        // Every reading is an integer number of counts.
        let mut e = Encoder::new(&spec, 1, H, [0.0; 2], [0.0; 2]);
        let r = e.read(0.123_456_789);
        assert_eq!((r / lsb).round() * lsb, r);
    }

    #[test]
    fn noise_has_the_stated_sigma_alone_and_with_quantization() {
        let sigma = 5e-5;
        let noisy = EncoderSpec {
            noise_rad: sigma,
            ..Default::default()
        };
        let (mean, sd) = std_of(&reading_errors(noisy, 200_000));
        assert!(mean.abs() < 0.01 * sigma, "mean {mean}");
        assert!((sd / sigma - 1.0).abs() < 0.02, "σ {sd} vs {sigma}");
        // The realistic encoder: noise then quantization add in quadrature (σ ≈ 2 LSB ≫ LSB/2).
        let spec = EncoderSpec::realistic();
        let lsb = spec.lsb();
        let (_, sd) = std_of(&reading_errors(spec, 200_000));
        let expect = (sigma * sigma + lsb * lsb / 12.0).sqrt();
        assert!((sd / expect - 1.0).abs() < 0.02, "σ {sd} vs {expect}");
    }

    #[test]
    fn velocity_estimate_lags_a_ramp_by_the_stated_time() {
        let spec = EncoderSpec {
            velocity_cutoff_hz: 50.0,
            ..Default::default()
        };
        let lag = ramp_lag_s(50.0, H);
        // The documented figures: 3.21 ms, within 1 % of 1/(2π·50 Hz) = 3.18 ms.
        assert!((lag - 3.2092e-3).abs() < 1e-7, "lag {lag}");
        assert!((lag * std::f64::consts::TAU * 50.0 - 1.0).abs() < 0.01);
        // q = ½·c·t² (a velocity ramp c·t), sampled every h: after the transient, the estimate
        // equals c·(t − lag).
        let c = 2.0;
        let mut e = Encoder::new(&spec, 1, H, [0.0; 2], [0.0; 2]);
        for n in 1..=500 {
            let t = n as f64 * H;
            e.sample([0.5 * c * t * t, 0.0], [c * t, 0.0]);
        }
        let t = 500.0 * H;
        let measured_lag = t - e.velocity()[0] / c;
        assert!(
            (measured_lag - lag).abs() < 1e-9,
            "lag {measured_lag} vs {lag}"
        );
    }

    #[test]
    fn velocity_estimate_has_its_bandwidth_at_the_cutoff() {
        let fc = 50.0;
        let spec = EncoderSpec {
            velocity_cutoff_hz: fc,
            ..Default::default()
        };
        // Amplitude of the estimate for a true velocity cos(ωt), projected onto sin and cos
        // over the last 2000 samples (whole cycles at 1, 50 and 250 Hz), after the transient.
        let gain = |f: f64| {
            let w = std::f64::consts::TAU * f;
            let mut e = Encoder::new(&spec, 1, H, [0.0; 2], [1.0, 0.0]);
            let (mut sc, mut ss) = (0.0, 0.0);
            for n in 1..=4000 {
                let t = n as f64 * H;
                e.sample([(w * t).sin() / w, 0.0], [(w * t).cos(), 0.0]);
                if n > 2000 {
                    sc += e.velocity()[0] * (w * t).cos();
                    ss += e.velocity()[0] * (w * t).sin();
                }
            }
            2.0 / 2000.0 * (sc * sc + ss * ss).sqrt()
        };
        // The discrete response: backward difference (sinc of ωh/2) times the first-order filter.
        let expect = |f: f64| {
            let x = std::f64::consts::TAU * f * H;
            let a = filter_coefficient(fc, H);
            let (re, im) = (1.0 - (1.0 - a) * x.cos(), (1.0 - a) * x.sin());
            (x / 2.0).sin() / (x / 2.0) * a / (re * re + im * im).sqrt()
        };
        for f in [1.0, fc, 5.0 * fc] {
            let g = gain(f);
            assert!((g - expect(f)).abs() < 1e-3, "{f} Hz: {g} vs {}", expect(f));
        }
        // Slow motion passes, the cutoff is the −3 dB point, 5·f_c is attenuated ≈ 5×.
        assert!((gain(1.0) - 1.0).abs() < 1e-3);
        assert!((gain(fc) / std::f64::consts::FRAC_1_SQRT_2 - 1.0).abs() < 0.01);
        assert!((0.18..0.21).contains(&gain(5.0 * fc)));
    }

    #[test]
    fn velocity_noise_at_rest_has_the_stated_sigma() {
        let spec = EncoderSpec::realistic();
        let a = filter_coefficient(spec.velocity_cutoff_hz, H);
        let lsb = spec.lsb();
        // Reading errors e (white, σ_e² = σ² + LSB²/12) through (e[n] − e[n−1])/h and the
        // low-pass: σ_v = (a/h)·σ_e·√(2/(2 − a)).
        let sigma_e = (spec.noise_rad.powi(2) + lsb * lsb / 12.0).sqrt();
        let expect = a / H * sigma_e * (2.0 / (2.0 - a)).sqrt();
        assert!((expect - 0.01464).abs() < 1e-4, "σ_v {expect}");
        let mut e = Encoder::new(&spec, 3, H, [0.7, -0.2], [0.0; 2]);
        let v: Vec<f64> = (0..200_000)
            .map(|_| {
                e.sample([0.7, -0.2], [0.0; 2]);
                e.velocity()[0]
            })
            .collect();
        let (mean, sd) = std_of(&v);
        assert!(mean.abs() < 1e-3, "mean {mean}");
        assert!((sd / expect - 1.0).abs() < 0.03, "σ_v {sd} vs {expect}");
    }

    #[test]
    fn same_seed_same_readings_and_off_passes_the_state_through() {
        let spec = EncoderSpec::realistic();
        let run = |seed| {
            let mut e = Encoder::new(&spec, seed, H, [0.1, 0.2], [0.0; 2]);
            for n in 0..100 {
                e.sample([0.1 + n as f64 * 1e-4, 0.2], [0.1, 0.0]);
            }
            (e.position(), e.velocity())
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
        let mut off = Encoder::new(&EncoderSpec::default(), 1, H, [0.1, 0.2], [0.3, 0.4]);
        off.sample([0.5, 0.6], [0.7, 0.8]);
        assert_eq!((off.position(), off.velocity()), ([0.5, 0.6], [0.7, 0.8]));
    }

    #[test]
    fn off_means_every_effect_off() {
        assert!(EncoderSpec::default().is_off());
        assert!(!EncoderSpec::realistic().is_off());
        let off = EncoderSpec::default();
        for on in [
            EncoderSpec {
                counts_per_rev: 1 << 18,
                ..off
            },
            EncoderSpec {
                noise_rad: 5e-5,
                ..off
            },
            EncoderSpec {
                velocity_cutoff_hz: 50.0,
                ..off
            },
        ] {
            assert!(!on.is_off(), "{on:?}");
        }
    }
}
