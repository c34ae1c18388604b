//! What an n-joint diagnosis did over a run, from its output tick by tick: the alarms, the
//! isolations with their α̂ and fit, the payload changes, the contacts. One bookkeeping for the in-process
//! loop and the multiprocess run (`supervisor robot run`), so that their reports agree.

use crate::robot_loop::DiagnosisRun;
use fdi::robot_observer::RobotDiagnosis;

#[derive(Debug, Clone, Default)]
pub struct DiagnosisLog {
    alarms_s: Vec<f64>,
    isolations: Vec<(f64, usize, f64)>,
    fits: Vec<(f64, f64)>,
    payload_changes: Vec<(f64, f64)>,
    contacts: Vec<(f64, [f64; 3], Option<f64>)>,
    last: RobotDiagnosis,
}

impl DiagnosisLog {
    /// The diagnosis of the tick at time `t`. Grows a vector only on an event (an alarm, an
    /// isolation, a payload change), a few times a run.
    pub fn record(&mut self, t: f64, d: &RobotDiagnosis) {
        if d.alarm && !self.last.alarm {
            self.alarms_s.push(t);
        }
        match (d.isolated, self.isolations.last_mut()) {
            (Some(j), Some(iso)) if self.last.isolated == Some(j) => {
                iso.2 = d.alpha_hat[j];
                let f = self.fits.last_mut().expect("one fit per isolation");
                f.0 = d.alpha_fit[j];
                if t >= iso.0 + 0.5 {
                    f.1 = f.1.min(d.alpha_fit[j]);
                }
            }
            (Some(j), _) => {
                self.isolations.push((t, j, d.alpha_hat[j]));
                self.fits.push((d.alpha_fit[j], 1.0));
            }
            _ => {}
        }
        match (d.payload_change_s, self.payload_changes.last_mut()) {
            (Some(tc), Some(p)) if p.0 == tc => p.1 = d.payload_kg,
            (Some(tc), _) => self.payload_changes.push((tc, d.payload_kg)),
            _ => {}
        }
        match (d.contact_s, self.last.contact_s) {
            (Some(tc), prev) if prev != Some(tc) => self.contacts.push((tc, d.contact_force, None)),
            (None, Some(_)) => {
                if let Some(c) = self.contacts.last_mut() {
                    c.2 = Some(t);
                }
            }
            _ => {}
        }
        self.last = *d;
    }

    /// The latest diagnosis recorded.
    pub fn last(&self) -> &RobotDiagnosis {
        &self.last
    }

    pub fn finish(self, comp_peak: Vec<f64>, guard_ticks: (u64, u64)) -> DiagnosisRun {
        DiagnosisRun {
            alarms_s: self.alarms_s,
            isolations: self.isolations,
            fits: self.fits,
            guard_ticks,
            comp_peak,
            payload_changes: self.payload_changes,
            contacts: self.contacts,
        }
    }
}
