//! Scoring a soak: which injected faults the fdi detected after their onset, which it found
//! already alarmed (a latched carry-over from the previous episode) and which it missed, from
//! the recorded columns alone.

use ftc::scenario::FaultSpec;

/// The recorded columns the scoring reads, one value per recorded tick (`docs/INTERFACES.md`
/// describes them). Ticks without an fdi output have `fdi_present` 0 and are skipped.
#[derive(Debug, Clone, Copy)]
pub struct Columns<'a> {
    pub t: &'a [f64],
    pub fdi_present: &'a [f64],
    pub alarm: &'a [f64],
    pub isolated_joint: &'a [f64],
}

/// How the fdi did against the injected faults.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Score {
    /// Faults judged (one that starts in the last second of the recording is not).
    pub injected: usize,
    /// Faults the fdi reacted to after their onset: a rising alarm edge or an isolation change
    /// to the fault's joint.
    pub detected: usize,
    /// Detected faults whose joint was isolated within the episode.
    pub isolated: usize,
    /// Faults that began while an earlier episode's alarm was still on and kept it on to the
    /// fault's end without a fresh edge: the fdi never showed it saw this fault, so the soak's
    /// verdict counts these as it counts misses.
    pub latched_carry_overs: Vec<FaultSpec>,
    pub missed: Vec<FaultSpec>,
    /// Rising alarm edges with no fault in force (nor cleared within the fdi's clear time).
    pub false_alarms: usize,
    /// Onset to detection of each detected fault (s).
    pub delays: Vec<f64>,
    /// Faults with their onset within a second of a masked stretch: not judged.
    pub under_lie: usize,
}

/// Scores the fdi's alarm and isolation columns against the injected faults. An episode runs
/// from a fault's onset to the next command on the same joint (its clear), plus 0.5 s for the
/// fdi to answer. Only a reaction after the onset counts as a detection: an alarm already on at
/// the onset may be a previous fault's, latched (the paper's M-ANFIS never clears; the observer
/// needs seconds to), and would credit the fdi with a fault it never saw.
///
/// `masked`: stretches (s) whose fdi outputs are not the fdi's own (a liar's): their ticks count
/// as without an output, and a fault whose onset is within a second of one is not judged.
pub fn score(c: &Columns, faults: &[FaultSpec], masked: &[(f64, f64)]) -> Score {
    let n =
        c.t.len()
            .min(c.fdi_present.len())
            .min(c.alarm.len())
            .min(c.isolated_joint.len());
    let (t, alarm, iso) = (&c.t[..n], &c.alarm[..n], &c.isolated_joint[..n]);
    let is_masked = |x: f64| masked.iter().any(|&(a, b)| x + 1e-9 >= a && x < b);
    let present: Vec<f64> = (0..n)
        .map(|i| {
            if is_masked(t[i]) {
                0.0
            } else {
                c.fdi_present[i]
            }
        })
        .collect();
    let on = |x: f64| x > 0.0;
    // prev[i]: the alarm and isolated joint of the last tick before i that had an fdi output,
    // so that a tick whose output is missing does not make an edge out of a steady alarm.
    let mut prev = Vec::with_capacity(n);
    let mut last = (0.0, 0.0);
    for i in 0..n {
        prev.push(last);
        if on(present[i]) {
            last = (alarm[i], iso[i]);
        }
    }
    let episodes: Vec<(FaultSpec, f64)> = faults
        .iter()
        .enumerate()
        .filter(|(_, f)| f.alpha > 0.0)
        .map(|(i, f)| {
            let end = faults[i + 1..]
                .iter()
                .find(|g| g.joint == f.joint)
                .map(|g| g.time)
                .unwrap_or(f64::INFINITY);
            (*f, end)
        })
        .collect();
    let mut s = Score::default();
    for (f, end) in &episodes {
        if masked
            .iter()
            .any(|&(a, b)| f.time + 1.0 >= a && f.time <= b + 1.0)
        {
            s.under_lie += 1;
            continue;
        }
        let joint = f.joint as f64;
        let win: Vec<usize> = (0..n)
            .filter(|&i| t[i] + 1e-9 >= f.time && t[i] < end + 0.5 && on(present[i]))
            .collect();
        let rises = |i: &usize| on(alarm[*i]) && !on(prev[*i].0);
        let isolates = |i: &usize| iso[*i] == joint && prev[*i].1 != joint;
        match win.iter().copied().find(|i| rises(i) || isolates(i)) {
            Some(i) => {
                s.injected += 1;
                s.detected += 1;
                s.delays.push(t[i] - f.time);
                if win.iter().any(|&k| k >= i && iso[k] == joint) {
                    s.isolated += 1;
                }
            }
            None if t.last().is_none_or(|&l| l <= f.time + 1.0) => {} // too late to judge
            None => {
                s.injected += 1;
                let latched = win.first().is_some_and(|&i| on(prev[i].0))
                    && win
                        .iter()
                        .take_while(|&&i| t[i] < *end)
                        .all(|&i| on(alarm[i]));
                if latched {
                    s.latched_carry_overs.push(*f);
                } else {
                    s.missed.push(*f);
                }
            }
        }
    }
    // False alarms: a rising alarm edge with no fault in force (nor just cleared: the fdi needs
    // its clear time to see a fault is gone).
    let in_fault = |x: f64| {
        episodes
            .iter()
            .any(|(f, end)| x + 1e-9 >= f.time && x < end + 5.0)
    };
    s.false_alarms = (0..n)
        .filter(|&i| on(present[i]) && on(alarm[i]) && !on(prev[i].0) && !in_fault(t[i]))
        .count();
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Recorded columns of `secs` seconds at 100 Hz, the fdi present at every tick but those in
    /// `absent`; `alarm` spans (from, to) are on, `iso` spans (from, to, joint) isolate.
    struct Rec {
        t: Vec<f64>,
        present: Vec<f64>,
        alarm: Vec<f64>,
        iso: Vec<f64>,
    }

    fn rec(secs: f64, alarm: &[(f64, f64)], iso: &[(f64, f64, u32)], absent: &[f64]) -> Rec {
        let n = (secs / ipc_types::DT).round() as usize;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * ipc_types::DT).collect();
        let inside = |x: f64, a: f64, b: f64| x + 1e-9 >= a && x + 1e-9 < b;
        let present = t
            .iter()
            .map(|&x| f64::from(!absent.iter().any(|&a| (x - a).abs() < 1e-9)))
            .collect();
        let alarm = t
            .iter()
            .map(|&x| f64::from(alarm.iter().any(|&(a, b)| inside(x, a, b))))
            .collect();
        let iso = t
            .iter()
            .map(|&x| {
                iso.iter()
                    .find(|&&(a, b, _)| inside(x, a, b))
                    .map_or(0.0, |s| f64::from(s.2))
            })
            .collect();
        Rec {
            t,
            present,
            alarm,
            iso,
        }
    }

    fn run(r: &Rec, faults: &[(f64, u32, f64)]) -> Score {
        run_masked(r, faults, &[])
    }

    fn run_masked(r: &Rec, faults: &[(f64, u32, f64)], masked: &[(f64, f64)]) -> Score {
        let faults: Vec<FaultSpec> = faults
            .iter()
            .map(|&(time, joint, alpha)| FaultSpec::abrupt(time, joint, alpha))
            .collect();
        let c = Columns {
            t: &r.t,
            fdi_present: &r.present,
            alarm: &r.alarm,
            isolated_joint: &r.iso,
        };
        // The absent ticks carry zeros, as the recorder writes them.
        let mut s = score(&c, &faults, masked);
        s.delays
            .iter_mut()
            .for_each(|d| *d = (*d * 1e6).round() / 1e6);
        s
    }

    #[test]
    fn an_alarm_latched_across_two_episodes_is_a_carry_over_not_a_detection() {
        // Joint 1 from 2 s to 5 s, joint 2 from 7 s to 10 s; the alarm rises at 2.01 s and stays
        // on (joint 1 isolated) to 13 s. One missing fdi output inside the second episode must
        // not count as a fresh edge.
        let mut r = rec(14.0, &[(2.01, 13.0)], &[(2.01, 13.0, 1)], &[8.0]);
        r.alarm[800] = 0.0;
        r.iso[800] = 0.0;
        let s = run(
            &r,
            &[(2.0, 1, 0.5), (5.0, 1, 0.0), (7.0, 2, 0.5), (10.0, 2, 0.0)],
        );
        assert_eq!(s.injected, 2);
        assert_eq!(s.detected, 1, "{s:?}");
        let carried: Vec<_> = s
            .latched_carry_overs
            .iter()
            .map(|f| (f.time, f.joint))
            .collect();
        assert_eq!(carried, vec![(7.0, 2)], "{s:?}");
        assert_eq!(s.isolated, 1);
        assert!(s.missed.is_empty(), "{s:?}");
        assert_eq!(s.delays, vec![0.01]);
        assert_eq!(s.false_alarms, 0);
    }

    #[test]
    fn a_fresh_rising_edge_after_onset_is_detected_with_its_own_delay() {
        // The first episode's alarm is still on at the second onset (6 s), drops at 6.5 s and
        // rises again at 6.8 s: detected at 6.8 s, not at the onset.
        let r = rec(12.0, &[(2.01, 6.5), (6.8, 9.5)], &[(2.01, 9.5, 1)], &[]);
        let s = run(
            &r,
            &[(2.0, 1, 0.5), (5.0, 1, 0.0), (6.0, 1, 0.4), (9.0, 1, 0.0)],
        );
        assert_eq!((s.injected, s.detected, s.isolated), (2, 2, 2), "{s:?}");
        assert!(s.latched_carry_overs.is_empty());
        assert_eq!(s.delays, vec![0.01, 0.8]);
    }

    #[test]
    fn an_isolation_change_to_the_faults_joint_counts_as_its_detection() {
        // The alarm stays on from the joint-1 episode; 0.3 s after the joint-2 onset the fdi
        // isolates joint 2: that is the detection of the second fault.
        let r = rec(
            12.0,
            &[(2.01, 10.0)],
            &[(2.01, 6.3, 1), (6.3, 10.0, 2)],
            &[],
        );
        let s = run(
            &r,
            &[(2.0, 1, 0.5), (5.0, 1, 0.0), (6.0, 2, 0.5), (9.0, 2, 0.0)],
        );
        assert_eq!((s.injected, s.detected, s.isolated), (2, 2, 2), "{s:?}");
        assert!(s.latched_carry_overs.is_empty());
        assert_eq!(s.delays, vec![0.01, 0.3]);
    }

    #[test]
    fn a_fault_the_fdi_never_reacts_to_is_missed() {
        // The second fault begins under the first one's alarm, which drops 0.3 s later and never
        // rises again; the third gets no alarm at all.
        let r = rec(16.0, &[(2.01, 5.3)], &[(2.01, 5.3, 1)], &[]);
        let s = run(
            &r,
            &[
                (2.0, 1, 0.5),
                (4.0, 1, 0.0),
                (5.0, 2, 0.5),
                (8.0, 2, 0.0),
                (10.0, 1, 0.25),
                (13.0, 1, 0.0),
            ],
        );
        assert_eq!((s.injected, s.detected), (3, 1), "{s:?}");
        assert!(s.latched_carry_overs.is_empty());
        let missed: Vec<_> = s.missed.iter().map(|f| (f.time, f.joint)).collect();
        assert_eq!(missed, vec![(5.0, 2), (10.0, 1)]);
    }

    #[test]
    fn a_liars_stretch_is_not_scored_but_a_fault_it_hides_still_excuses_the_alarm_after_it() {
        // A liar from 3 s to 8 s alarms on a healthy arm at 3.5 s; a fault on joint 2 begins
        // inside its stretch at 6 s and lasts to 11 s, and the honest fdi back at 8 s alarms on
        // it at 8.2 s. A fault at 14 s, well after, is scored as usual.
        let r = rec(
            18.0,
            &[(3.5, 8.0), (8.2, 11.3), (14.01, 16.0)],
            &[(3.5, 8.0, 1), (8.2, 11.3, 2), (14.01, 16.0, 1)],
            &[],
        );
        let faults = [
            (6.0, 2, 0.5),
            (11.0, 2, 0.0),
            (14.0, 1, 0.5),
            (16.0, 1, 0.0),
        ];
        let s = run_masked(&r, &faults, &[(3.0, 8.0)]);
        assert_eq!((s.under_lie, s.injected, s.detected), (1, 1, 1), "{s:?}");
        assert_eq!(s.false_alarms, 0, "{s:?}");
        assert_eq!(s.delays, vec![0.01]);
        // Unmasked, the liar's alarm on the healthy arm is a false alarm.
        let s = run(&r, &faults);
        assert_eq!((s.under_lie, s.false_alarms), (0, 1), "{s:?}");
    }
}
