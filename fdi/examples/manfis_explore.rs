use fdi::anfis::{train, Dataset, TrainOptions, rmse};
use fdi::dataset::{healthy_rows, Row};
use fdi::protocol::{Protocol, TRAIN, TEST};
use std::time::Instant;

fn est_data(rows: &[Row], which: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut x = vec![]; let mut y = vec![]; let mut base = vec![];
    for r in rows {
        x.extend_from_slice(&[r.tau[0], r.tau[1], r.q_prev[0], r.q_prev[1], r.qd_prev[0], r.qd_prev[1]]);
        let (b, truth) = match which {
            0 | 1 => (r.q_prev[which] + 0.01 * r.qd_prev[which], r.q[which]),
            _ => (r.qd_prev[which - 2], r.qd[which - 2]),
        };
        y.push(truth - b); base.push(truth - b);
    }
    (x, y, base)
}

fn main() {
    let p = Protocol::default_protocol();
    let t0 = Instant::now();
    let stride: u64 = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(5);
    let epochs: usize = std::env::args().nth(2).map(|s| s.parse().unwrap()).unwrap_or(10);
    let train_rows = healthy_rows(&p, TRAIN, 1.0, stride, 2, || {});
    println!("sim train {} rows {:?}", train_rows.len(), t0.elapsed());
    let t0 = Instant::now();
    let test_rows = healthy_rows(&p, TEST, 1.0, 1, 2, || {});
    println!("sim test {} rows {:?}", test_rows.len(), t0.elapsed());
    for w in 0..4 {
        let (x, y, _) = est_data(&train_rows, w);
        let d = Dataset::new(x, 6, y).unwrap();
        let (xt, yt, _) = est_data(&test_rows, w);
        let dt = Dataset::new(xt, 6, yt.clone()).unwrap();
        let t0 = Instant::now();
        let (m, rep) = train(&d, None, &TrainOptions { epochs, ..Default::default() }, &mut |_, _| {}).unwrap();
        let el = t0.elapsed();
        let euler = (yt.iter().map(|v| v * v).sum::<f64>() / yt.len() as f64).sqrt();
        let mut maxe: f64 = 0.0; let mut maxb: f64 = 0.0;
        for (i, row) in dt.inputs().chunks(6).enumerate() { maxe = maxe.max((yt[i]-m.predict(row)).abs()); maxb = maxb.max(yt[i].abs()); }
        println!("est {w}: train {:.3e} test {:.3e} euler {:.3e}  max test err {:.3e} euler max {:.3e} ({:?}, best epoch {})", rep.epoch_rmse[rep.best_epoch], rmse(&m, &dt).unwrap(), euler, maxe, maxb, el, rep.best_epoch);
    }
}
