//! The pure pieces of the scale measurements: medians over repeated runs, per-tick maxima over
//! receivers, the payload's fill and checksum, and the size lists of the command line.

use report::metrics::{Hist, Percentiles};

/// Words of the payload header: tick, write start, send stamp, checksum, length in words.
pub(crate) const HDR_WORDS: usize = 5;

/// Median of `v` (the mean of the middle two for an even count); NaN for none.
pub(crate) fn median(v: &[f64]) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// The median of each percentile over repeated runs of one point; `max` is the largest of the
/// runs' maxima and `count` their sum, so nothing of a noisy run is hidden.
pub(crate) fn median_percentiles(runs: &[Percentiles]) -> Percentiles {
    let pick = |f: fn(&Percentiles) -> f64| median(&runs.iter().map(f).collect::<Vec<_>>());
    Percentiles {
        p50: pick(|p| p.p50),
        p99: pick(|p| p.p99),
        p999: pick(|p| p.p999),
        max: runs.iter().map(|p| p.max).fold(0.0, f64::max),
        count: runs.iter().map(|p| p.count).sum(),
    }
}

/// Per tick, the latest of the receivers' delays (ns; 0 = not received): the delivery to the
/// last subscriber. Ticks below `from` are warm-up. Returns the histogram and the ticks that
/// some receiver never got.
pub(crate) fn last_delivery(receivers: &[Vec<u64>], from: usize, to: usize) -> (Hist, u64) {
    let mut h = Hist::default();
    let mut lost = 0;
    for k in from..to {
        let mut worst = 0u64;
        let mut missing = receivers.is_empty();
        for r in receivers {
            match r.get(k).copied().unwrap_or(0) {
                0 => missing = true,
                d => worst = worst.max(d),
            }
        }
        if missing {
            lost += 1;
        } else {
            h.record_ns(worst);
        }
    }
    (h, lost)
}

/// Writes tick `tick`'s pattern into `data` and returns its checksum. Every word is stored, so
/// the sender touches every byte it claims to send.
#[inline]
pub(crate) fn fill(data: &mut [u64], tick: u64) -> u64 {
    let seed = tick.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let mut sum = 0u64;
    for (i, w) in data.iter_mut().enumerate() {
        let v = seed ^ i as u64;
        *w = v;
        sum = sum.wrapping_add(v);
    }
    sum
}

/// [`fill`] into not yet initialised shared memory (a loaned iceoryx2 slice).
#[inline]
pub(crate) fn fill_uninit(data: &mut [std::mem::MaybeUninit<u64>], tick: u64) -> u64 {
    let seed = tick.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let mut sum = 0u64;
    for (i, w) in data.iter_mut().enumerate() {
        let v = seed ^ i as u64;
        w.write(v);
        sum = sum.wrapping_add(v);
    }
    sum
}

/// The receiver's read of every word.
#[inline]
pub(crate) fn checksum(data: &[u64]) -> u64 {
    data.iter().fold(0u64, |a, &w| a.wrapping_add(w))
}

/// A size with an optional binary suffix: `64`, `4K`, `64KiB`, `1M`, `4MiB` (bytes).
pub(crate) fn parse_size(s: &str) -> Result<usize, String> {
    let t = s.trim();
    let (num, mult) = match t.find(|c: char| !c.is_ascii_digit()) {
        None => (t, 1usize),
        Some(i) => {
            let m = match t[i..].to_ascii_lowercase().as_str() {
                "b" => 1,
                "k" | "kib" => 1 << 10,
                "m" | "mib" => 1 << 20,
                other => return Err(format!("size '{s}': unknown unit '{other}' (use K or M)")),
            };
            (&t[..i], m)
        }
    };
    let n: usize = num
        .parse()
        .map_err(|_| format!("size '{s}' is not a number of bytes"))?;
    let bytes = n
        .checked_mul(mult)
        .ok_or_else(|| format!("size '{s}' is too large"))?;
    let min = 8 * (HDR_WORDS + 1);
    if bytes < min || !bytes.is_multiple_of(8) || bytes > 64 << 20 {
        return Err(format!(
            "payload size '{s}' must be a multiple of 8 bytes from {min} B to 64 MiB"
        ));
    }
    Ok(bytes)
}

/// 64 B, 4 KiB, 1 MiB … for tables and axes.
pub(crate) fn fmt_bytes(b: usize) -> String {
    if b >= 1 << 20 && b.is_multiple_of(1 << 20) {
        format!("{} MiB", b >> 20)
    } else if b >= 1 << 10 && b.is_multiple_of(1 << 10) {
        format!("{} KiB", b >> 10)
    } else {
        format!("{b} B")
    }
}

/// `a / b` to three decimals, where both are positive.
pub(crate) fn ratio(a: f64, b: f64) -> Option<f64> {
    (a > 0.0 && b > 0.0 && a.is_finite() && b.is_finite())
        .then(|| (a / b * 1000.0).round() / 1000.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pct(p50: f64, p99: f64, max: f64, count: u64) -> Percentiles {
        Percentiles {
            p50,
            p99,
            p999: p99,
            max,
            count,
        }
    }

    #[test]
    fn median_of_odd_even_and_empty() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&[]).is_nan());
        assert_eq!(median(&[f64::NAN, 5.0]), 5.0);
    }

    #[test]
    fn median_percentiles_keeps_the_worst_max_and_all_counts() {
        let m = median_percentiles(&[
            pct(10.0, 100.0, 900.0, 300),
            pct(12.0, 80.0, 200.0, 300),
            pct(11.0, 400.0, 5000.0, 299),
        ]);
        assert_eq!((m.p50, m.p99, m.max, m.count), (11.0, 100.0, 5000.0, 899));
    }

    #[test]
    fn last_delivery_takes_the_latest_receiver_and_counts_gaps() {
        // tick 0 is warm-up; tick 2 never reached the second receiver.
        let a = vec![1, 10_000, 20_000, 30_000];
        let b = vec![1, 50_000, 0, 10_000];
        let (h, lost) = last_delivery(&[a, b], 1, 4);
        let p = h.percentiles();
        assert_eq!(lost, 1);
        assert_eq!(p.count, 2);
        // HDR histograms keep 3 significant digits.
        assert!((p.max - 50.0).abs() < 0.1, "{}", p.max);
        // No receivers at all: nothing was delivered.
        assert_eq!(last_delivery(&[], 0, 3).1, 3);
    }

    #[test]
    fn checksum_matches_fill_and_sees_one_flipped_word() {
        let mut d = vec![0u64; 1000];
        let sum = fill(&mut d, 42);
        assert_eq!(checksum(&d), sum);
        let mut u = vec![std::mem::MaybeUninit::<u64>::uninit(); 1000];
        assert_eq!(fill_uninit(&mut u, 42), sum);
        assert_ne!(
            fill(&mut d.clone(), 43),
            sum,
            "another tick, another pattern"
        );
        d[500] ^= 1 << 7;
        assert_ne!(checksum(&d), sum);
    }

    #[test]
    fn sizes_parse_with_units_and_refuse_nonsense() {
        assert_eq!(parse_size("64"), Ok(64));
        assert_eq!(parse_size("4K"), Ok(4096));
        assert_eq!(parse_size("64KiB"), Ok(65536));
        assert_eq!(parse_size("4M"), Ok(4 << 20));
        assert!(parse_size("4G").unwrap_err().contains("unit"));
        assert!(parse_size("40").unwrap_err().contains("multiple of 8"));
        assert!(parse_size("65").unwrap_err().contains("multiple of 8"));
        assert!(parse_size("K").unwrap_err().contains("not a number"));
        assert!(parse_size("128M").unwrap_err().contains("64 MiB"));
        assert_eq!(fmt_bytes(64), "64 B");
        assert_eq!(fmt_bytes(4096), "4 KiB");
        assert_eq!(fmt_bytes(4 << 20), "4 MiB");
    }
}
