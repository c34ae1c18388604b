//! Generalized bell membership function and its partial derivatives.

use serde::{Deserialize, Serialize};

/// Generalized bell membership function (MATLAB `gbellmf`):
/// μ(x) = 1 / (1 + |(x − c)/a|^(2b)).
///
/// `a` is the half width (must stay > 0), `b` the slope, `c` the centre.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Bell {
    pub a: f64,
    pub b: f64,
    pub c: f64,
}

/// Partial derivatives of μ with respect to (a, b, c) at one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BellGrad {
    pub da: f64,
    pub db: f64,
    pub dc: f64,
}

impl Bell {
    pub const fn new(a: f64, b: f64, c: f64) -> Self {
        Self { a, b, c }
    }

    /// μ(x). `(t²)^b` instead of `|t|^(2b)`: same value, one `powf`, no `abs`.
    #[inline]
    pub fn eval(&self, x: f64) -> f64 {
        let t = (x - self.c) / self.a;
        1.0 / (1.0 + (t * t).powf(self.b))
    }

    /// μ(x) and its partial derivatives.
    ///
    /// With t = (x − c)/a, u = (t²)^b, D = (1 + u)²:
    /// ∂μ/∂a = 2b·u/(a·D), ∂μ/∂b = −ln(t²)·u/D, ∂μ/∂c = 2b·u/((x − c)·D);
    /// the last two are 0 at x = c (their limit for b > 1/2).
    ///
    /// u/D is computed as u·μ², which stays finite when u overflows (then it
    /// is 0, the true limit) instead of producing inf/inf.
    #[inline]
    pub fn eval_grad(&self, x: f64) -> (f64, BellGrad) {
        let d = x - self.c;
        let t = d / self.a;
        let t2 = t * t;
        let u = t2.powf(self.b);
        let mu = 1.0 / (1.0 + u);
        let s = if u.is_finite() { u * mu * mu } else { 0.0 };
        let two_b_s = 2.0 * self.b * s;
        let da = two_b_s / self.a;
        let db = if t2 > 0.0 { -t2.ln() * s } else { 0.0 };
        let dc = if d != 0.0 { two_b_s / d } else { 0.0 };
        (mu, BellGrad { da, db, dc })
    }

    /// All parameters finite and `a > 0`.
    pub fn is_valid(&self) -> bool {
        self.a.is_finite() && self.b.is_finite() && self.c.is_finite() && self.a > 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
    }

    #[test]
    fn values_and_derivatives_by_hand() {
        let mf = Bell::new(2.0, 3.0, 1.0);

        // x = 3: t = 1, u = 1, D = 4.
        let (mu, g) = mf.eval_grad(3.0);
        assert!(close(mu, 0.5, 1e-15));
        assert!(close(mf.eval(3.0), 0.5, 1e-15));
        assert!(close(g.da, 2.0 * 3.0 * 1.0 / (2.0 * 4.0), 1e-15)); // 0.75
        assert!(close(g.db, 0.0, 1e-15)); // ln(1) = 0
        assert!(close(g.dc, 2.0 * 3.0 / (2.0 * 4.0), 1e-15)); // 0.75

        // x = 0: t = −1/2, t² = 1/4, u = 1/64, D = (65/64)².
        let (mu, g) = mf.eval_grad(0.0);
        assert!(close(mu, 64.0 / 65.0, 1e-15));
        assert!(close(g.da, 192.0 / 4225.0, 1e-14));
        assert!(close(g.db, 4f64.ln() * 64.0 / 4225.0, 1e-14));
        assert!(close(g.dc, -384.0 / 4225.0, 1e-14));

        // At the centre: μ = 1, every derivative 0 (no NaN from ln 0 or 0/0).
        let (mu, g) = mf.eval_grad(1.0);
        assert_eq!(mu, 1.0);
        assert_eq!((g.da, g.db, g.dc), (0.0, 0.0, 0.0));

        // Far away: u overflows, μ → 0, derivatives → 0, all finite.
        let (mu, g) = Bell::new(1e-3, 50.0, 0.0).eval_grad(1e6);
        assert_eq!(mu, 0.0);
        assert!(g.da == 0.0 && g.db == 0.0 && g.dc == 0.0);
    }

    #[test]
    fn derivatives_match_central_differences() {
        let mfs = [
            Bell::new(2.0, 3.0, 1.0),
            Bell::new(0.7, 1.3, -0.4),
            Bell::new(1.5, 2.0, 0.25),
        ];
        let xs = [-2.0, -0.9, -0.1, 0.3, 0.8, 1.7, 3.2];
        for mf in mfs {
            for &x in &xs {
                let (_, g) = mf.eval_grad(x);
                let h = 1e-6;
                let fd = |f: &dyn Fn(f64) -> Bell, p: f64| {
                    (f(p + h).eval(x) - f(p - h).eval(x)) / (2.0 * h)
                };
                let fa = fd(&|p| Bell::new(p, mf.b, mf.c), mf.a);
                let fb = fd(&|p| Bell::new(mf.a, p, mf.c), mf.b);
                let fc = fd(&|p| Bell::new(mf.a, mf.b, p), mf.c);
                assert!(close(g.da, fa, 1e-7), "da {mf:?} x={x}: {} vs {fa}", g.da);
                assert!(close(g.db, fb, 1e-7), "db {mf:?} x={x}: {} vs {fb}", g.db);
                assert!(close(g.dc, fc, 1e-7), "dc {mf:?} x={x}: {} vs {fc}", g.dc);
            }
        }
    }

    #[test]
    fn validity_needs_every_parameter_finite_and_a_positive() {
        assert!(Bell::new(1.0, 2.0, 0.0).is_valid());
        for bad in [
            Bell::new(f64::INFINITY, 2.0, 0.0),
            Bell::new(1.0, f64::NAN, 0.0),
            Bell::new(1.0, 2.0, f64::NEG_INFINITY),
            Bell::new(0.0, 2.0, 0.0),
            Bell::new(-1.0, 2.0, 0.0),
        ] {
            assert!(!bad.is_valid(), "{bad:?}");
        }
    }
}
