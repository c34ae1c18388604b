//! Eq. (8): a seeded, time-varying model uncertainty of at most ±5 % on M, V and G.
//!
//! Each of the three terms is scaled by 1 + bound·s(t), where s(t) is a sum of three sinusoids with
//! seeded frequencies (0.1–2 rad/s) and phases whose weights sum to one, so |s(t)| ≤ 1 always and
//! ‖M + η_M‖ ≤ 1.05‖M‖ as the paper asks. Smooth in t, so RK4 keeps its order; a pure function of
//! (seed, t), so every process and the in-process loop agree exactly.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

const WAVES: usize = 3;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Uncertainty {
    pub bound: f64,
    // [term][wave] = (weight, omega, phase)
    waves: [[(f64, f64, f64); WAVES]; 3],
}

impl Uncertainty {
    /// The uncertainty drawn from `seed` with the given bound (0.05 for the paper's 5 %).
    pub fn seeded(seed: u64, bound: f64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_0008);
        let mut waves = [[(0.0, 0.0, 0.0); WAVES]; 3];
        for term in waves.iter_mut() {
            let raw: [f64; WAVES] = std::array::from_fn(|_| rng.random_range(0.2..1.0));
            let sum: f64 = raw.iter().sum();
            for (w, r) in term.iter_mut().zip(raw) {
                *w = (
                    r / sum,
                    rng.random_range(0.1..2.0),
                    rng.random_range(0.0..std::f64::consts::TAU),
                );
            }
        }
        Self { bound, waves }
    }

    /// No uncertainty: the true plant equals the nominal model.
    pub fn none() -> Self {
        Self {
            bound: 0.0,
            waves: [[(0.0, 0.0, 0.0); WAVES]; 3],
        }
    }

    /// Scaling factors (k_M, k_V, k_G) at time t, each within [1 − bound, 1 + bound].
    #[inline]
    pub fn factors(&self, t: f64) -> [f64; 3] {
        // 1 + 0·s is exactly 1 for any finite s: the ideal plant's exact arm skips the sines.
        if self.bound == 0.0 {
            return [1.0; 3];
        }
        let mut k = [1.0; 3];
        for (ki, term) in k.iter_mut().zip(&self.waves) {
            let s: f64 = term.iter().map(|(w, om, ph)| w * (om * t + ph).sin()).sum();
            *ki += self.bound * s;
        }
        k
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounded_by_five_percent_and_time_varying() {
        let u = Uncertainty::seeded(42, 0.05);
        let mut lo = [f64::MAX; 3];
        let mut hi = [f64::MIN; 3];
        for i in 0..100_000 {
            let k = u.factors(i as f64 * 0.01);
            for j in 0..3 {
                assert!((k[j] - 1.0).abs() <= 0.05 + 1e-15);
                lo[j] = lo[j].min(k[j]);
                hi[j] = hi[j].max(k[j]);
            }
        }
        // It really varies: each term spans most of its band over 1000 s.
        for j in 0..3 {
            assert!(
                hi[j] - lo[j] > 0.05,
                "term {j} spans only {}",
                hi[j] - lo[j]
            );
        }
    }

    #[test]
    fn seeded_is_reproducible_and_seeds_differ() {
        assert_eq!(Uncertainty::seeded(1, 0.05), Uncertainty::seeded(1, 0.05));
        assert_ne!(
            Uncertainty::seeded(1, 0.05).factors(3.0),
            Uncertainty::seeded(2, 0.05).factors(3.0)
        );
        assert_eq!(Uncertainty::none().factors(5.0), [1.0; 3]);
    }
}
