//! What the n-joint plant does when the controller's torque does not arrive in time: the
//! two-joint plant's policy (`crate::safety`) for any URDF arm. For the first `hold_s` of
//! missed ticks in a row the last torque is held; after that the plant brakes: a computed-torque
//! position hold at the posture where braking began, critically damped (ω = 5 rad/s), on the
//! URDF's model (RNEA). It stands for the drives' brakes and holds the arm still under gravity
//! until a controller answers again.

use crate::safety::{SafetyMode, SafetyPolicy};
use robot::{Robot, Workspace, MAX_JOINTS};

/// Torque held after a miss before braking (s): 5 ticks of the paper's 100 Hz, 50 at 1 kHz.
pub const HOLD_S: f64 = 0.05;

#[derive(Debug, Clone)]
pub struct RobotSafety {
    hold_ticks: u32,
    brake_kp: f64,
    brake_kd: f64,
    consecutive_misses: u32,
    mode: SafetyMode,
    brake_at: [f64; MAX_JOINTS],
    ws: Workspace,
}

impl RobotSafety {
    pub fn new(rate_hz: f64) -> Self {
        let p = SafetyPolicy::default();
        Self {
            hold_ticks: (HOLD_S * rate_hz).round().max(1.0) as u32,
            brake_kp: p.brake_kp,
            brake_kd: p.brake_kd,
            consecutive_misses: 0,
            mode: SafetyMode::Normal,
            brake_at: [0.0; MAX_JOINTS],
            ws: Workspace::default(),
        }
    }

    pub fn mode(&self) -> SafetyMode {
        self.mode
    }

    /// The torque for the coming tick into `tau`, which holds the last one on entry: `fresh`
    /// when a torque arrived, else the policy's.
    pub fn choose(
        &mut self,
        fresh: Option<&[f64]>,
        tau: &mut [f64],
        q: &[f64],
        qd: &[f64],
        robot: &Robot,
    ) {
        if let Some(t) = fresh {
            self.consecutive_misses = 0;
            self.mode = SafetyMode::Normal;
            tau.copy_from_slice(t);
            return;
        }
        self.consecutive_misses += 1;
        if self.consecutive_misses <= self.hold_ticks {
            self.mode = SafetyMode::Hold;
            return;
        }
        let n = q.len();
        if self.mode != SafetyMode::Brake {
            self.brake_at[..n].copy_from_slice(q);
            self.mode = SafetyMode::Brake;
        }
        let mut acc = [0.0; MAX_JOINTS];
        for j in 0..n {
            acc[j] = -self.brake_kp * (q[j] - self.brake_at[j]) - self.brake_kd * qd[j];
        }
        robot.inverse_dynamics(&mut self.ws, q, qd, &acc[..n], tau);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot_plant::{RobotPlant, RobotPlantConfig};

    /// A Panda moving at 0.2 rad/s per joint whose controller stops answering: 50 ticks of the
    /// last torque, then the brake stops it and holds it against gravity.
    #[test]
    fn a_silent_controller_gets_the_last_torque_for_50_ms_then_the_brake_holds_the_arm() {
        let r = Robot::shipped("panda", &robot::Options::default()).unwrap();
        let q0 = [0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.7];
        let mut cfg = RobotPlantConfig::at(1000.0, &q0);
        cfg.qd0 = vec![0.2; 7];
        cfg.uncertainty_bound = 0.0;
        let mut plant = RobotPlant::new(r.clone(), &cfg).unwrap();
        let mut s = RobotSafety::new(1000.0);
        let mut g = [0.0; 7];
        r.gravity_torque(&mut Workspace::default(), &q0, &mut g);
        let mut tau = g;
        s.choose(Some(&g), &mut tau, plant.q(), plant.qd(), &r);
        assert_eq!(s.mode(), SafetyMode::Normal);
        for k in 0..50 {
            s.choose(None, &mut tau, plant.q(), plant.qd(), &r);
            assert_eq!((s.mode(), tau), (SafetyMode::Hold, g), "tick {k}");
            plant.advance(&tau);
        }
        s.choose(None, &mut tau, plant.q(), plant.qd(), &r);
        assert_eq!(s.mode(), SafetyMode::Brake);
        let at: Vec<f64> = plant.q().to_vec();
        for _ in 0..3000 {
            plant.advance(&tau);
            s.choose(None, &mut tau, plant.q(), plant.qd(), &r);
        }
        // 3 s later: at rest (the URDF's friction is not in the brake's model; it only helps),
        // within the distance the motion at braking carried it.
        for (j, (q, qd)) in plant.q().iter().zip(plant.qd()).enumerate() {
            assert!(qd.abs() < 1e-3, "joint {} q̇ {qd}", j + 1);
            assert!((q - at[j]).abs() < 0.1, "joint {}", j + 1);
        }
        s.choose(Some(&g), &mut tau, plant.q(), plant.qd(), &r);
        assert_eq!((s.mode(), tau), (SafetyMode::Normal, g));
    }
}
