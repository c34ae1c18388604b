//! The two halves of an epoch: the least-squares consequents (blocked normal equations) and the
//! exact premise gradient, with the premise step and MATLAB's step-size rule.

use nalgebra::{Cholesky, DMatrix, DMatrixView, DVector, DVectorView};

use fdi::anfis::{Anfis, AnfisError, BellGrad, MAX_INPUTS, MAX_MFS};

use super::{check_inputs, check_lse_size, Dataset, A_FLOOR};

/// Rows per block in the normal-equation accumulation (see `accumulate`).
const BLOCK_ROWS: usize = 128;
/// Column panel width of the lower-triangular block update.
const PANEL: usize = 64;

/// Least-squares estimate of all consequents of `model` for fixed premises
/// (the LSE half of an epoch), replacing `model.consequents`.
///
/// The regressor row of a sample is `[w̄_r·z_1 … w̄_r·z_n, w̄_r]` for every
/// rule r. Those columns are nearly collinear (Σ_r w̄_r = 1, and adjacent
/// rules' w̄ differ little), so cond(AᵀA) reaches 1e17 and the plain normal
/// equations are singular in double precision. The solve is therefore
/// ridge-regularized, (AᵀA + λI)θ = Aᵀy, by Cholesky:
/// * it is what MATLAB computes: its recursive least squares started at
///   θ₀ = 0, S₀ = γI with γ = 1e6 ends at exactly (AᵀA + I/γ)⁻¹Aᵀy, so the
///   default λ = 1e-6 reproduces `anfis`;
/// * it makes the system positive definite (eigenvalues ≥ λ, so Cholesky
///   cannot break down) and picks the small-norm solution in the
///   near-null directions instead of huge cancelling consequents;
/// * the bias it adds shrinks like λ/N: on an exactly representable plane
///   it leaves an RMSE of 2e-8 with 5000 rows (3.5e-7 with 300), far below
///   any useful fit error.
///
/// QR/SVD of A would avoid squaring the condition number but needs the
/// whole N×P matrix in memory (5000×448 here), costs 2–4× the flops, and
/// still needs a regularization to choose among near-equivalent solutions.
/// Accumulating AᵀA block by block keeps memory at P² + 128·P.
pub fn fit_consequents(model: &mut Anfis, data: &Dataset, ridge: f64) -> Result<(), AnfisError> {
    if !(ridge.is_finite() && ridge >= 0.0) {
        return Err(AnfisError::InvalidOption {
            name: "ridge",
            value: ridge,
        });
    }
    model.validate()?;
    check_inputs(model, data)?;
    Workspace::new(model)?.fit_consequents(model, data, ridge)
}

/// Outcome of the step-size rule.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepChange {
    Keep,
    Decrease,
    Increase,
}

/// MATLAB's step-size rule on the training errors `errors[0..=i]` (i the
/// current epoch) given the epoch `last_change` of the previous change (0
/// when there was none, as in MATLAB):
/// * decrease when the last five errors alternate
///   e[i] < e[i−1] > e[i−2] < e[i−3] > e[i−4] (oscillation: step too long);
/// * otherwise increase after four consecutive decreases
///   e[i] < e[i−1] < e[i−2] < e[i−3] < e[i−4];
/// * nothing within 4 epochs of the previous change (i − last_change < 4).
pub fn step_size_change(errors: &[f64], last_change: usize) -> StepChange {
    let Some(i) = errors.len().checked_sub(1) else {
        return StepChange::Keep;
    };
    if i < 4 || i - last_change.min(i) < 4 {
        return StepChange::Keep;
    }
    let e = &errors[i - 4..=i];
    if e[4] < e[3] && e[3] > e[2] && e[2] < e[1] && e[1] > e[0] {
        StepChange::Decrease
    } else if e[4] < e[3] && e[3] < e[2] && e[2] < e[1] && e[1] < e[0] {
        StepChange::Increase
    } else {
        StepChange::Keep
    }
}

/// θ ← θ − ss·g/‖g‖₂ over all premise parameters (ordered input, MF, then
/// a, b, c), keeping a ≥ A_FLOOR. A zero or non-finite gradient is skipped.
pub(super) fn premise_step(model: &mut Anfis, grad: &[f64], ss: f64) {
    let norm = grad.iter().map(|g| g * g).sum::<f64>().sqrt();
    if !(norm > 0.0 && norm.is_finite()) {
        return;
    }
    let scale = ss / norm;
    let mut g = grad.chunks_exact(3);
    for mf in model.mfs.iter_mut().flatten() {
        let Some(d) = g.next() else { return };
        mf.a = (mf.a - scale * d[0]).max(A_FLOOR);
        mf.b -= scale * d[1];
        mf.c -= scale * d[2];
    }
}

/// Buffers reused across rows and epochs.
pub(super) struct Workspace {
    n: usize,
    counts: [usize; MAX_INPUTS],
    rules: usize,
    /// Lower triangle of AᵀA (+ λI), P×P.
    ata: DMatrix<f64>,
    aty: DVector<f64>,
    /// `BLOCK_ROWS` regressor rows, row-major (row i = `block[i*P..(i+1)*P]`).
    block: Vec<f64>,
    block_y: Vec<f64>,
    w: Vec<f64>,
    f: Vec<f64>,
}

/// Per-row forward quantities on the stack.
struct RowEval {
    z: [f64; MAX_INPUTS],
    mu: [[f64; MAX_MFS]; MAX_INPUTS],
    dmu: [[BellGrad; MAX_MFS]; MAX_INPUTS],
}

impl Workspace {
    pub(super) fn new(model: &Anfis) -> Result<Self, AnfisError> {
        let n = model.n_inputs();
        let rules = model.n_rules();
        check_lse_size(rules, n)?;
        let p = rules * (n + 1);
        let mut counts = [0usize; MAX_INPUTS];
        for (c, m) in counts.iter_mut().zip(&model.mfs) {
            *c = m.len();
        }
        Ok(Self {
            n,
            counts,
            rules,
            ata: DMatrix::zeros(p, p),
            aty: DVector::zeros(p),
            block: vec![0.0; BLOCK_ROWS * p],
            block_y: vec![0.0; BLOCK_ROWS],
            w: vec![0.0; rules],
            f: vec![0.0; rules],
        })
    }

    fn params(&self) -> usize {
        self.rules * (self.n + 1)
    }

    /// Membership values (and optionally derivatives) of one row.
    fn eval_row(&self, model: &Anfis, x: &[f64], with_grad: bool) -> RowEval {
        let zero = BellGrad {
            da: 0.0,
            db: 0.0,
            dc: 0.0,
        };
        let mut r = RowEval {
            z: [0.0; MAX_INPUTS],
            mu: [[0.0; MAX_MFS]; MAX_INPUTS],
            dmu: [[zero; MAX_MFS]; MAX_INPUTS],
        };
        for (j, (&xj, mfs)) in x.iter().zip(&model.mfs).enumerate() {
            let z = model.normalizer.apply_one(j, xj);
            r.z[j] = z;
            for (k, mf) in mfs.iter().enumerate() {
                if with_grad {
                    let (m, g) = mf.eval_grad(z);
                    r.mu[j][k] = m;
                    r.dmu[j][k] = g;
                } else {
                    r.mu[j][k] = mf.eval(z);
                }
            }
        }
        r
    }

    /// Unnormalized firing strengths of all rules into `self.w` as the
    /// Kronecker product μ_1 ⊗ … ⊗ μ_n (last input fastest), expanded in
    /// place from the back; returns Σw.
    fn weights(&mut self, r: &RowEval) -> f64 {
        let w = &mut self.w;
        w[0] = 1.0;
        let mut len = 1;
        for j in 0..self.n {
            let m = self.counts[j];
            let mu = &r.mu[j];
            for i in (0..len).rev() {
                let v = w[i];
                for k in (0..m).rev() {
                    w[i * m + k] = v * mu[k];
                }
            }
            len *= m;
        }
        w.iter().sum()
    }

    /// Accumulates AᵀA and Aᵀy over all rows, then solves the ridge system.
    pub(super) fn fit_consequents(
        &mut self,
        model: &mut Anfis,
        data: &Dataset,
        ridge: f64,
    ) -> Result<(), AnfisError> {
        self.normal_equations(model, data)?;
        let p = self.params();
        for i in 0..p {
            self.ata[(i, i)] += ridge;
        }
        let ata = std::mem::replace(&mut self.ata, DMatrix::zeros(0, 0));
        // Cholesky reads only the lower triangle, which is all we filled.
        let chol = Cholesky::new(ata).ok_or(AnfisError::Singular)?;
        chol.solve_mut(&mut self.aty);
        self.ata = chol.unpack_dirty();
        if self.aty.iter().any(|v| !v.is_finite()) {
            return Err(AnfisError::Singular);
        }
        model.consequents.copy_from_slice(self.aty.as_slice());
        Ok(())
    }

    /// The consequents for each ridge of `grid`, λ = s·tr(AᵀA)/P (s relative to the mean
    /// eigenvalue of AᵀA, so that one grid fits any row count and input scale), pulled toward
    /// `prior` (θ₀; None: toward 0): (AᵀA + λI)θ = Aᵀy + λθ₀. The one of lowest RMSE on `check`
    /// is left in `model.consequents`; returns its s, its λ and that RMSE. A λ whose system is not
    /// positive definite is skipped, and only if every one is the epoch fails.
    ///
    /// AᵀA and Aᵀy are formed once (the row loop is most of an epoch's cost); each λ costs one
    /// Cholesky of P×P and one pass over the checking rows.
    pub(super) fn fit_consequents_on_check(
        &mut self,
        model: &mut Anfis,
        data: &Dataset,
        check: &Dataset,
        grid: &[f64],
        prior: Option<&[f64]>,
    ) -> Result<(f64, f64, f64), AnfisError> {
        self.normal_equations(model, data)?;
        let p = self.params();
        let mean_eig = (0..p).map(|i| self.ata[(i, i)]).sum::<f64>() / p as f64;
        let mut best: Option<(f64, f64, f64, Vec<f64>)> = None;
        for &s in grid {
            let lambda = s * mean_eig;
            let Some(theta) = self.solve(lambda, prior) else {
                continue;
            };
            model.consequents.copy_from_slice(theta.as_slice());
            let e = super::rmse(model, check)?;
            if e.is_finite() && best.as_ref().is_none_or(|(_, _, b, _)| e < *b) {
                best = Some((s, lambda, e, theta.as_slice().to_vec()));
            }
        }
        let (s, lambda, e, theta) = best.ok_or(AnfisError::Singular)?;
        model.consequents.copy_from_slice(&theta);
        Ok((s, lambda, e))
    }

    /// The consequents for a fixed ridge `lambda` pulled toward `prior` (θ₀):
    /// (AᵀA + λI)θ = Aᵀy + λθ₀.
    pub(super) fn fit_consequents_toward(
        &mut self,
        model: &mut Anfis,
        data: &Dataset,
        lambda: f64,
        prior: &[f64],
    ) -> Result<(), AnfisError> {
        self.normal_equations(model, data)?;
        let theta = self
            .solve(lambda, Some(prior))
            .ok_or(AnfisError::Singular)?;
        model.consequents.copy_from_slice(theta.as_slice());
        Ok(())
    }

    /// (AᵀA + λI)⁻¹(Aᵀy + λθ₀) from the accumulated normal equations, which are left as they
    /// are for the next λ; None when the system is not positive definite or the solution is
    /// not finite.
    fn solve(&self, lambda: f64, prior: Option<&[f64]>) -> Option<DVector<f64>> {
        let mut a = self.ata.clone();
        let mut rhs = self.aty.clone();
        for i in 0..self.params() {
            a[(i, i)] += lambda;
        }
        if let Some(t0) = prior {
            for (r, t) in rhs.iter_mut().zip(t0) {
                *r += lambda * t;
            }
        }
        // Cholesky reads only the lower triangle, which is all `normal_equations` fills.
        Cholesky::new(a)?.solve_mut(&mut rhs);
        rhs.iter().all(|v| v.is_finite()).then_some(rhs)
    }

    /// AᵀA (lower triangle) and Aᵀy of the consequents' regressors over all rows of `data`.
    fn normal_equations(&mut self, model: &Anfis, data: &Dataset) -> Result<(), AnfisError> {
        let p = self.params();
        let stride = self.n + 1;
        self.ata.fill(0.0);
        self.aty.fill(0.0);
        let mut filled = 0;
        for (x, y) in data.rows() {
            let r = self.eval_row(model, x, false);
            let s = self.weights(&r);
            if !(s > 0.0 && s.is_finite()) {
                return Err(AnfisError::NoRuleFired);
            }
            let inv = 1.0 / s;
            let row = &mut self.block[filled * p..(filled + 1) * p];
            for (dst, &w) in row.chunks_exact_mut(stride).zip(&self.w) {
                let wn = w * inv;
                for (d, &z) in dst.iter_mut().zip(&r.z[..self.n]) {
                    *d = wn * z;
                }
                dst[self.n] = wn;
            }
            self.block_y[filled] = y;
            filled += 1;
            if filled == BLOCK_ROWS {
                self.accumulate(filled);
                filled = 0;
            }
        }
        if filled > 0 {
            self.accumulate(filled);
        }
        Ok(())
    }

    /// AᵀA += BᵀB and Aᵀy += Bᵀy for the first `k` rows B of the block.
    ///
    /// A per-row rank-1 update (`syger`) streams the whole P² triangle
    /// through the cache for every row and is memory bound; blocking
    /// `BLOCK_ROWS` rows turns it into matrix products that nalgebra hands
    /// to matrixmultiply's packed kernels. Only the lower triangle is formed,
    /// panel by panel (ata[j0.., j0..j0+w] += Bᵀ[j0.., :]·B[:, j0..j0+w]),
    /// which halves the flops relative to a full BᵀB.
    fn accumulate(&mut self, k: usize) {
        let p = self.params();
        let data = &self.block[..k * p];
        // Bᵀ as a P×k view (column i = regressor row i) and B as k×P.
        let bt = DMatrixView::from_slice_with_strides(data, p, k, 1, p);
        let b = DMatrixView::from_slice_with_strides(data, k, p, p, 1);
        let mut j0 = 0;
        while j0 < p {
            let w = PANEL.min(p - j0);
            self.ata.view_mut((j0, j0), (p - j0, w)).gemm(
                1.0,
                &bt.rows(j0, p - j0),
                &b.columns(j0, w),
                1.0,
            );
            j0 += w;
        }
        let y = DVectorView::from_slice(&self.block_y[..k], k);
        self.aty.gemv(1.0, &bt, &y, 1.0);
    }

    /// E = Σ (y − o)² and its gradient with respect to every premise
    /// parameter (order: input, MF, then a, b, c) into `grad`.
    ///
    /// ∂o/∂w_r = (f_r − o)/Σw, and ∂w_r/∂μ_jk = Π_{l≠j} μ_l (for the rules
    /// using MF k of input j), formed from prefix and suffix products rather
    /// than w_r/μ_jk so that an underflowed μ does not divide by zero.
    pub(super) fn error_and_gradient(
        &mut self,
        model: &Anfis,
        data: &Dataset,
        grad: &mut [f64],
    ) -> Result<f64, AnfisError> {
        let n = self.n;
        let stride = n + 1;
        grad.fill(0.0);
        // Offsets of each input's MFs in `grad` (3 entries per MF).
        let mut offset = [0usize; MAX_INPUTS];
        for j in 1..n {
            offset[j] = offset[j - 1] + 3 * self.counts[j - 1];
        }
        let mut sse = 0.0;
        for (x, y) in data.rows() {
            let r = self.eval_row(model, x, true);
            let s = self.weights(&r);
            if !(s > 0.0 && s.is_finite()) {
                return Err(AnfisError::NoRuleFired);
            }
            let z = &r.z[..n];
            let mut swf = 0.0;
            for ((f, &w), c) in self
                .f
                .iter_mut()
                .zip(&self.w)
                .zip(model.consequents.chunks_exact(stride))
            {
                *f = c[..n].iter().zip(z).fold(c[n], |acc, (p, z)| acc + p * z);
                swf += w * *f;
            }
            let o = swf / s;
            let e = y - o;
            sse += e * e;

            // dO[j][k] = ∂o/∂μ_jk.
            let mut d_o = [[0.0f64; MAX_MFS]; MAX_INPUTS];
            let mut idx = [0usize; MAX_INPUTS];
            for &f in &self.f {
                let g = (f - o) / s;
                let mut suffix = [1.0f64; MAX_INPUTS + 1];
                for j in (0..n).rev() {
                    suffix[j] = suffix[j + 1] * r.mu[j][idx[j]];
                }
                let mut prefix = 1.0;
                for j in 0..n {
                    d_o[j][idx[j]] += g * prefix * suffix[j + 1];
                    prefix *= r.mu[j][idx[j]];
                }
                let mut j = n;
                while j > 0 {
                    j -= 1;
                    idx[j] += 1;
                    if idx[j] < self.counts[j] {
                        break;
                    }
                    idx[j] = 0;
                }
            }
            let de_do = -2.0 * e;
            for j in 0..n {
                for k in 0..self.counts[j] {
                    let c = de_do * d_o[j][k];
                    let dm = r.dmu[j][k];
                    let gi = &mut grad[offset[j] + 3 * k..offset[j] + 3 * k + 3];
                    gi[0] += c * dm.da;
                    gi[1] += c * dm.db;
                    gi[2] += c * dm.dc;
                }
            }
        }
        Ok(sse)
    }
}
