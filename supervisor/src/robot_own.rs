//! A third party's fdi in the n-joint stack (`robot run --fdi-command`): what the supervisor
//! prints of its diagnosis, and, with `--guard`, the supervisor's own momentum observer that
//! its isolations must agree with before the compensation acts on them (issue 26's
//! independent check; `ftc::robot_check` is the rule).

use crate::robot_run::RunArgs;
use crate::robot_setup::Setup;
use ipc_types::StateSampleV3;
use sim::robot_loop::DiagnosisRun;
use std::fmt::Write as _;

/// The supervisor's own momentum observer on the states it receives and the check of a third
/// party's isolations against it (`--guard` with `--fdi-command` or `--swap-command`; with the
/// shipped fdi alone it would recompute the very same observer).
pub(crate) struct Own {
    n: usize,
    obs: fdi::robot_observer::RobotObserver,
    pub(crate) check: ftc::robot_check::OwnCheck,
    pub(crate) last: fdi::robot_observer::RobotDiagnosis,
}

/// How long after the own residual of a joint was last out of its band an isolation of it may
/// still act (s): a real loss's residual follows τ_j through zero.
const OWN_HOLD_S: f64 = 0.5;

impl Own {
    pub(crate) fn observe(&mut self, s: &StateSampleV3, prev_tick: Option<u64>) {
        let n = self.n;
        let k = s.header.tick;
        // A state the supervisor missed restarts the integral, as in the fdi process.
        let contiguous = k > 0 && prev_tick == Some(k - 1);
        self.last = self.obs.step(
            s.t,
            &s.q[..n],
            &s.qd[..n],
            contiguous.then_some(&s.tau_cmd_prev[..n]),
        );
        self.check.observe(s.t, &self.last);
    }
}

pub(crate) fn own_check(a: &RunArgs, setup: &Setup) -> anyhow::Result<Option<Own>> {
    if !(a.guard && (a.fdi_command.is_some() || a.swap_command.is_some())) {
        return Ok(None);
    }
    // With the shipped fdi first (a third party's swapped in later), its bands are the run's.
    let model = match &setup.cfg.fdi {
        Some(m) => m.clone(),
        None => {
            crate::robot_sim_cli::fit_bands(a.calibration_runs, 0.0, &setup.robot, &setup.cfg)?.0
        }
    };
    let check =
        ftc::robot_check::OwnCheck::new(&model.bands, OWN_HOLD_S).map_err(anyhow::Error::msg)?;
    let obs = fdi::robot_observer::RobotObserver::new(
        setup.robot.clone(),
        model,
        setup.cfg.plant.rate_hz,
    )
    .map_err(anyhow::Error::msg)?;
    Ok(Some(Own {
        n: setup.robot.dof(),
        obs,
        check,
        last: Default::default(),
    }))
}

/// What a third party's fdi said, in the lines `robot sim` prints for its own.
pub(crate) fn own_fdi_lines(setup: &Setup, d: &DiagnosisRun) -> String {
    let mut s = String::from("diagnosis: your fdi process (--fdi-command):\n");
    if d.alarms_s.is_empty() {
        s.push_str("  no alarm\n");
    }
    for t in &d.alarms_s {
        let _ = writeln!(s, "  alarm at {t:.3} s");
    }
    for &(t, j, alpha) in &d.isolations {
        let _ = writeln!(
            s,
            "  joint {} ({}) isolated at {t:.3} s, α̂ {alpha:.3}",
            j + 1,
            setup.robot.joints()[j].name
        );
    }
    s
}
