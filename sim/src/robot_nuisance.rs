//! Seeded nuisance events for the n-joint arm (issue 25): contacts at the tip with random
//! times, durations, sizes and directions, and encoder outliers of random joints and sizes
//! (ChaCha8, one stream per seed), for tests and benchmarks to draw the same events every run.

use plant::robot_nuisance::{EncoderSpike, TipContact};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The ranges contacts are drawn from: start (s), duration (s) and force (N) uniform, the
/// direction uniform on the sphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactRanges {
    pub start_s: (f64, f64),
    pub duration_s: (f64, f64),
    pub force_n: (f64, f64),
}

impl ContactRanges {
    /// Issue 25's family: 50–500 ms, 5–30 N, starting between `from` and `to` s.
    pub fn issue25(from: f64, to: f64) -> Self {
        Self {
            start_s: (from, to),
            duration_s: (0.05, 0.5),
            force_n: (5.0, 30.0),
        }
    }
}

fn uniform(rng: &mut ChaCha8Rng, (lo, hi): (f64, f64)) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// One contact per seed.
pub fn draw_contact(seed: u64, r: &ContactRanges) -> TipContact {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let start_s = uniform(&mut rng, r.start_s);
    let duration_s = uniform(&mut rng, r.duration_s);
    let size = uniform(&mut rng, r.force_n);
    // Uniform on the sphere: z uniform in [−1, 1], the azimuth uniform.
    let z = uniform(&mut rng, (-1.0, 1.0));
    let phi = uniform(&mut rng, (0.0, std::f64::consts::TAU));
    let rho = (1.0 - z * z).sqrt();
    TipContact {
        force: [size * rho * phi.cos(), size * rho * phi.sin(), size * z],
        start_s,
        duration_s,
    }
}

/// One encoder outlier per seed on one of `joints` joints, |size| uniform in `mrad` with a
/// random sign, at a time uniform in `at_s`.
pub fn draw_spike(seed: u64, joints: usize, mrad: (f64, f64), at_s: (f64, f64)) -> EncoderSpike {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let joint = rng.random_range(0..joints);
    let size = uniform(&mut rng, mrad) * 1e-3;
    let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
    EncoderSpike {
        joint,
        rad: sign * size,
        at_s: uniform(&mut rng, at_s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_stay_in_their_ranges_and_repeat_per_seed() {
        let r = ContactRanges::issue25(3.0, 8.0);
        for seed in 0..200 {
            let c = draw_contact(seed, &r);
            assert_eq!(c, draw_contact(seed, &r));
            let f = c.force.iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!((5.0..=30.0).contains(&f), "{f}");
            assert!((0.05..=0.5).contains(&c.duration_s));
            assert!((3.0..=8.0).contains(&c.start_s));
            let s = draw_spike(seed, 7, (0.5, 5.0), (2.0, 3.0));
            assert!(s.joint < 7 && (0.5e-3..=5e-3).contains(&s.rad.abs()));
        }
        assert_ne!(draw_contact(1, &r), draw_contact(2, &r));
    }
}
