//! Other instances of a robot: what the arm on the bench is, against its URDF. Each instance
//! scales every moving body's mass and inertia by its own factor drawn uniformly from
//! [1 − spread, 1 + spread] (seeded, ChaCha8), the controller and the diagnosis keeping the
//! URDF's nominal model. Train and test draw from different seeds.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robot::Robot;

/// One drawn instance: the robot the plant integrates, and its factors per body.
#[derive(Debug, Clone)]
pub struct Instance {
    pub seed: u64,
    pub robot: Robot,
    pub scales: Vec<f64>,
}

pub fn draw(nominal: &Robot, seed: u64, spread: f64) -> Result<Instance, String> {
    if !(0.0..1.0).contains(&spread) {
        return Err(format!("mass spread {spread} is outside [0, 1)"));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let scales: Vec<f64> = (0..nominal.dof())
        .map(|_| 1.0 + spread * (2.0 * rng.random::<f64>() - 1.0))
        .collect();
    let robot = nominal
        .with_body_scales(&scales)
        .map_err(|e| e.to_string())?;
    Ok(Instance {
        seed,
        robot,
        scales,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_seeded_inside_the_spread_and_differ_between_seeds() {
        let panda = Robot::shipped("panda", &robot::Options::default()).unwrap();
        let a = draw(&panda, 7, 0.1).unwrap();
        let b = draw(&panda, 7, 0.1).unwrap();
        let c = draw(&panda, 8, 0.1).unwrap();
        assert_eq!(a.scales, b.scales);
        assert_ne!(a.scales, c.scales);
        assert!(a
            .scales
            .iter()
            .chain(&c.scales)
            .all(|s| (0.9..=1.1).contains(s)));
        assert!(draw(&panda, 1, 1.0).unwrap_err().contains("spread 1"));
    }
}
