//! Tests of the plots: a synthetic run renders every figure at the stated size, short and
//! fdi-free recordings render too, and the helpers handle degenerate input.

use super::axes::{clip_y, decimate, pad_range, BUCKETS};
use super::data::Data;
use super::panel::split_sharp_turns;
use super::stats::stats;
use super::*;
use crate::metrics::Report;
use crate::record::{columns, Recording};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// A fresh, empty directory under the system temp dir.
fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ftc_plots_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create temp dir");
    d
}

/// A small deterministic pseudo-random generator (xorshift64*), in [0, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn noise(&mut self) -> f64 {
        2.0 * self.next() - 1.0
    }
}

/// A plausible recording of `rows` ticks at 100 Hz: a 50 % torque loss on joint 1 from row
/// `fault`, the alarm from row `fault + 10`, joint 1 isolated from row 570, an fdi gap in
/// rows 400–409, and fdi output everywhere else when `with_fdi` (from row 5 on).
pub(super) fn synthetic_csv(rows: usize, with_fdi: bool) -> String {
    let fault = 240usize;
    let alarm_row = 250usize;
    let iso_row = 570usize;
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut out = columns().collect::<Vec<_>>().join(",");
    out.push('\n');
    let mut prev_applied = [0.0f64; 2];
    for k in 0..rows {
        let t = k as f64 * 0.01;
        let tf = fault as f64 * 0.01;
        let faulty = k >= fault;
        let since = (t - tf).max(0.0);
        let bump = if faulty {
            0.02 * (1.0 - (-since * 8.0).exp()) * (-since * 1.5).exp()
        } else {
            0.0
        };
        let e1 = 0.7 * (-3.0 * t).exp() + bump + 2e-4 * rng.noise();
        let e2 = -0.1 * (-3.0 * t).exp() + 0.2 * bump + 2e-4 * rng.noise();
        let (r1, r2) = (0.8 * (t / 2.0).cos(), 0.8 * (t / 2.0).sin());
        let (q1, q2) = (r1 - e1, r2 - e2);
        let alpha1 = if faulty { 0.5 } else { 0.0 };
        let comp = if k > alarm_row + 2 { 2.0 } else { 1.0 };
        let tau1 = comp * (19.62 * q1.cos() + 9.81 * (q1 + q2).cos()) + 80.0 * e1;
        let tau2 = 9.81 * (q1 + q2).cos() + 60.0 * e2;
        let warmup = if rows >= 50 { 5 } else { 0 };
        let fdi = with_fdi && k >= warmup && !(400..410).contains(&k);
        let deadline = 1.0e12 + k as f64 * 1.0e7;
        let jitter = 40_000.0 + 20_000.0 * rng.next() + if k % 97 == 13 { 400_000.0 } else { 0.0 };
        let wake = deadline + jitter.round();
        let state_stamp = wake + 4_000.0;
        let mut v: HashMap<&str, f64> = HashMap::new();
        let ramp = if k > alarm_row {
            1.0 - (-(t - alarm_row as f64 * 0.01)).exp()
        } else {
            0.0
        };
        let r_q1 = 1e-5 * rng.noise()
            + if faulty {
                3e-4 * (1.0 - (-since * 10.0).exp())
            } else {
                0.0
            };
        let r_qd1 = 1e-3 * rng.noise()
            + if faulty {
                0.02 * (-since * 2.0).exp()
            } else {
                0.0
            };
        let isolated = k >= iso_row;
        for (name, val) in [
            ("tick", k as f64),
            ("t", t),
            ("deadline_ns", deadline),
            ("wake_ns", wake),
            ("state_stamp_ns", state_stamp),
            ("q1", q1),
            ("q2", q2),
            ("qd1", -0.4 * (t / 2.0).sin()),
            ("qd2", 0.4 * (t / 2.0).cos()),
            ("q1_ref", r1),
            ("q2_ref", r2),
            ("qd1_ref", -0.4 * (t / 2.0).sin()),
            ("qd2_ref", 0.4 * (t / 2.0).cos()),
            ("tau1", tau1),
            ("tau2", tau2),
            ("tau_applied1_prev", prev_applied[0]),
            ("tau_applied2_prev", prev_applied[1]),
            ("alpha1_true", alpha1),
            ("alpha2_true", 0.0),
            ("torque_stamp_ns", state_stamp + 30_000.0),
            (
                "rtt_prev_ns",
                if k == 0 {
                    0.0
                } else {
                    (35_000.0 + 10_000.0 * rng.next()).round()
                },
            ),
            ("fdi_present", fdi as u8 as f64),
            ("fdi_instance", if fdi { 1.0 } else { 0.0 }),
            (
                "fdi_stamp_ns",
                if fdi {
                    state_stamp + (60_000.0 + 25_000.0 * rng.next()).round()
                } else {
                    0.0
                },
            ),
            ("r_q1", r_q1),
            ("r_q2", 1e-5 * rng.noise()),
            ("r_qd1", r_qd1),
            ("r_qd2", 1e-3 * rng.noise()),
            ("r_qdot1", r_q1 * 30.0 + 1e-4 * rng.noise()),
            ("r_qdot2", 1e-4 * rng.noise()),
            ("alarm", (k >= alarm_row) as u8 as f64),
            ("isolated_joint", if isolated { 1.0 } else { 0.0 }),
            (
                "f_hat1",
                if isolated {
                    alpha1 * tau1 * (0.95 + 0.05 * rng.noise())
                } else {
                    0.0
                },
            ),
            ("f_hat2", 0.0),
            (
                "alpha_hat1",
                if isolated {
                    0.48 + 0.01 * rng.noise()
                } else {
                    0.0
                },
            ),
            ("alpha_hat2", 0.0),
            ("kp1", 100.0 + 50.0 * ramp),
            ("kp2", 100.0),
            ("ki1", 200.0 + 100.0 * ramp),
            ("ki2", 200.0),
            ("kv1", 20.0 + 10.0 * ramp),
            ("kv2", 20.0),
            ("comp1", comp),
            ("comp2", 1.0),
            ("gains_seq", if k > alarm_row { 1.0 } else { 0.0 }),
            ("safety_mode", 0.0),
            ("deadline_misses", 0.0),
            (
                "plant_compute_ns",
                (18_000.0 + 4_000.0 * rng.next()).round(),
            ),
            (
                "controller_compute_ns",
                (5_000.0 + 1_000.0 * rng.next() + if k == 300 { 250_000.0 } else { 0.0 }).round(),
            ),
            (
                "fdi_compute_ns",
                if fdi {
                    (70_000.0 + 15_000.0 * rng.next()).round()
                } else {
                    0.0
                },
            ),
            ("torque_present", 1.0),
        ] {
            v.insert(name, val);
        }
        prev_applied = [(1.0 - alpha1) * tau1, tau2];
        let row: Vec<String> = columns()
            .map(|c| format!("{}", v.get(c).copied().unwrap_or(0.0)))
            .collect();
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

fn write_recording(dir: &Path, csv: &str) -> Recording {
    let path = dir.join("recording.csv");
    std::fs::write(&path, csv).expect("write recording");
    Recording::read(&path).expect("read recording")
}

/// Checks the PNG signature and reads width and height from the IHDR chunk.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).expect("read png");
    assert!(b.len() > 24, "{} too short", path.display());
    assert_eq!(
        &b[..8],
        b"\x89PNG\r\n\x1a\n",
        "{} is not a PNG",
        path.display()
    );
    assert_eq!(
        &b[12..16],
        b"IHDR",
        "{}: first chunk is not IHDR",
        path.display()
    );
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    (be(16), be(20))
}

const ALL: [&str; 7] = FILES;

fn check_pngs(dir: &Path, set: &PlotSet, names: &[&str], min_bytes: u64) {
    assert_eq!(set.files.len(), names.len(), "files: {:?}", set.files);
    for name in names {
        let p = dir.join(name);
        assert!(set.files.contains(&p), "{name} not in the plot set");
        let len = std::fs::metadata(&p).expect("png exists").len();
        assert!(len > min_bytes, "{name} is only {len} bytes");
        assert_eq!(png_size(&p), (WIDTH, HEIGHT), "{name} dimensions");
    }
}

#[test]
fn plots_render_synthetic_run() {
    // PLOTS_DEMO_OUT=/some/dir keeps the recording and the plots there for a look.
    let keep = std::env::var_os("PLOTS_DEMO_OUT").map(PathBuf::from);
    let dir = match &keep {
        Some(d) => {
            std::fs::create_dir_all(d).expect("create demo dir");
            d.clone()
        }
        None => temp_dir("synthetic"),
    };
    let rec = write_recording(&dir, &synthetic_csv(600, true));
    assert_eq!(rec.len(), 600);
    let d = Data::new(&rec).expect("data");
    let (tf, j, a) = d.ev.fault.expect("fault found");
    assert!((tf - 2.40).abs() < 1e-9 && j == 1 && a == 0.5);
    assert!((d.ev.detect.expect("detection") - 2.50).abs() < 1e-9);
    assert_eq!(
        d.ev.isolate.map(|(t, j)| ((t * 100.0).round() as i64, j)),
        Some((570, 1))
    );

    let th = Thresholds {
        r_q: [(-1e-4, 1e-4), (-1e-4, 1e-4)],
        r_qd: [(-5e-3, 5e-3), (-5e-3, 5e-3)],
        r_q_dot: [(-3e-3, 3e-3), (-3e-3, 3e-3)],
    };
    let report = Report {
        clock: "realtime".into(),
        ftc: "gs".into(),
        seed: 7,
        ..Default::default()
    };
    let set = render_with(&rec, Some(&report), Some(&th), &dir).expect("render");
    check_pngs(&dir, &set, &ALL, 10_000);
    if keep.is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn plots_render_short_and_fdi_free_recordings() {
    // Three ticks, no report.
    let dir = temp_dir("short");
    let rec = write_recording(&dir, &synthetic_csv(3, true));
    let set = render(&rec, None, &dir).expect("render 3 ticks");
    check_pngs(&dir, &set, &ALL, 1_000);

    // No fdi output at all: everything but the residual plot, lockstep title.
    let dir2 = temp_dir("nofdi");
    let rec = write_recording(&dir2, &synthetic_csv(300, false));
    let report = Report {
        clock: "lockstep".into(),
        ..Default::default()
    };
    let set = render(&rec, Some(&report), &dir2).expect("render without fdi");
    let names: Vec<&str> = ALL
        .iter()
        .copied()
        .filter(|n| *n != "fig5_residuals.png")
        .collect();
    check_pngs(&dir2, &set, &names, 1_000);
    assert!(!dir2.join("fig5_residuals.png").exists());

    // One tick of constant values.
    let dir3 = temp_dir("one");
    let rec = write_recording(&dir3, &synthetic_csv(1, false));
    render(&rec, None, &dir3).expect("render 1 tick");

    // No ticks: an error, not a panic.
    let dir4 = temp_dir("empty");
    let rec = write_recording(&dir4, &synthetic_csv(0, false));
    assert!(render(&rec, None, &dir4).is_err());
    for d in [dir, dir2, dir3, dir4] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn plots_helpers_handle_degenerate_input() {
    assert_eq!(pad_range(0.0, 0.0), (-1.0, 1.0));
    let (lo, hi) = pad_range(100.0, 100.0);
    assert!(lo < 100.0 && hi > 100.0);
    // A line leaving and re-entering the band is split in two.
    let seg = [(0.0, 0.0), (1.0, 10.0), (2.0, 0.0)];
    let c = clip_y(&seg, -1.0, 1.0);
    assert_eq!(c.len(), 2);
    assert!(c.iter().flatten().all(|p| p.1 >= -1.0 && p.1 <= 1.0));
    // Decimation keeps the extremes.
    let long: Vec<(f64, f64)> = (0..100_000)
        .map(|i| (i as f64, if i == 54_321 { 7.0 } else { (i as f64).sin() }))
        .collect();
    let dec = decimate(&long, (0.0, 99_999.0));
    assert!(dec.len() <= 4 * BUCKETS + 4);
    assert!(dec.iter().any(|p| p.1 == 7.0));
    // A zigzag is cut at every reversal; same-pixel points are merged.
    let zig = [
        (0.0, 0.0),
        (1.0, 10.0),
        (2.0, 0.0),
        (2.0, 0.01),
        (3.0, 10.0),
    ];
    let px = |p: &(f64, f64)| ((p.0 * 10.0) as i32, (p.1 * -10.0) as i32);
    let pieces = split_sharp_turns(&zig, px);
    assert_eq!(pieces.len(), 3);
    assert!(pieces.iter().all(|p| p.len() == 2));
    let s = stats(&[1.0, 2.0, 3.0, 4.0]).expect("stats");
    assert_eq!((s.p50, s.p99, s.max), (2.0, 4.0, 4.0));
    assert!(stats(&[]).is_none());
}
