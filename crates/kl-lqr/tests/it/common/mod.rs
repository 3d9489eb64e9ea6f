//! Shared helpers of the kl-lqr integration tests: random well-conditioned problems, a small
//! dense linear algebra of our own (Cholesky, solves, inverses — deliberately not the crate's),
//! independent LQR recursions, and comparison/finiteness checks.
#![allow(dead_code, non_snake_case)]

use faer::{Col, Mat, MatRef};
use kl_lqr::{KlLqrError, KlLqrSolver, LqrProblem};
use lingauss::{LinGaussDynamics, LinGaussPolicy, QuadraticCost};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

// Not every test module uses every builder.
#[allow(unused_imports)]
pub use lingauss::strategies::seeded::{rand_col, rand_mat, rand_spd, uniform};

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A random orthogonal `n × n` matrix (modified Gram–Schmidt on a uniform matrix).
pub fn rand_orthogonal(rng: &mut ChaCha8Rng, n: usize) -> Mat<f64> {
    let mut q = rand_mat(rng, n, n, -1.0, 1.0);
    for j in 0..n {
        for p in 0..j {
            let d: f64 = (0..n).map(|i| q[(i, j)] * q[(i, p)]).sum();
            for i in 0..n {
                q[(i, j)] -= d * q[(i, p)];
            }
        }
        let nrm = (0..n).map(|i| q[(i, j)] * q[(i, j)]).sum::<f64>().sqrt();
        for i in 0..n {
            q[(i, j)] /= nrm;
        }
    }
    q
}

/// `Q diag(eig) Qᵀ`, exactly symmetric.
pub fn with_eigenvalues(q: &Mat<f64>, eig: &[f64]) -> Mat<f64> {
    let n = eig.len();
    let mut s = Mat::zeros(n, n);
    for i in 0..n {
        for j in 0..=i {
            let v: f64 = (0..n).map(|l| q[(i, l)] * eig[l] * q[(j, l)]).sum();
            s[(i, j)] = v;
            s[(j, i)] = v;
        }
    }
    s
}

/// One problem, with the raw parts it was built from.
pub struct Problem {
    pub dynamics: LinGaussDynamics,
    pub cost: QuadraticCost,
    pub prev: LinGaussPolicy,
    /// `Σ̄_t⁻¹` by our own inversion of the covariances handed to `LinGaussPolicy::new`.
    pub prev_precision: Vec<Mat<f64>>,
}

impl Problem {
    pub fn lqr(&self) -> LqrProblem<'_> {
        LqrProblem::new(&self.dynamics, &self.cost, &self.prev).expect("shapes agree")
    }
    pub fn solver(&self) -> KlLqrSolver<'_> {
        KlLqrSolver::new(self.lqr())
    }
    pub fn horizon(&self) -> usize {
        self.prev.horizon()
    }
    pub fn dx(&self) -> usize {
        self.prev.dx()
    }
    pub fn du(&self) -> usize {
        self.prev.du()
    }
}

/// Dynamics `Fm_t = [I + 0.2 R | 0.5 R']`, `fv_t ∈ [−0.5, 0.5]`, small SPD noise.
pub fn random_dynamics(
    rng: &mut ChaCha8Rng,
    t_len: usize,
    dx: usize,
    du: usize,
) -> LinGaussDynamics {
    let mut fm = Vec::new();
    let mut fv = Vec::new();
    let mut w = Vec::new();
    for _ in 0..t_len {
        let r = rand_mat(rng, dx, dx + du, -1.0, 1.0);
        fm.push(Mat::from_fn(dx, dx + du, |i, j| {
            if j < dx {
                (if i == j { 1.0 } else { 0.0 }) + 0.2 * r[(i, j)]
            } else {
                0.5 * r[(i, j)]
            }
        }));
        fv.push(rand_col(rng, dx, -0.5, 0.5));
        w.push(rand_spd(rng, dx, 0.01 / dx as f64, 0.001));
    }
    let x0mu = rand_col(rng, dx, -1.0, 1.0);
    let x0sigma = rand_spd(rng, dx, 0.01 / dx as f64, 0.001);
    LinGaussDynamics::new(fm, fv, w, x0mu, x0sigma).expect("valid dynamics")
}

/// Cost `Cm_t = B Bᵀ/n + 0.5 I` (SPD, well conditioned), `cv_t, cc_t ∈ [−1, 1]`.
pub fn random_cost(rng: &mut ChaCha8Rng, t_len: usize, n: usize) -> QuadraticCost {
    let cc = (0..t_len).map(|_| uniform(rng, -1.0, 1.0)).collect();
    let cv = (0..t_len).map(|_| rand_col(rng, n, -1.0, 1.0)).collect();
    let cm = (0..t_len)
        .map(|_| rand_spd(rng, n, 1.0 / n as f64, 0.5))
        .collect();
    QuadraticCost::new(cc, cv, cm).expect("valid cost")
}

/// Reference policy: gains and offsets in `[−1, 1]`, `Σ̄_t = C Cᵀ/dU + 0.2 I`.
pub fn random_policy(
    rng: &mut ChaCha8Rng,
    t_len: usize,
    dx: usize,
    du: usize,
) -> (LinGaussPolicy, Vec<Mat<f64>>) {
    let K = (0..t_len)
        .map(|_| rand_mat(rng, du, dx, -1.0, 1.0))
        .collect();
    let k = (0..t_len).map(|_| rand_col(rng, du, -1.0, 1.0)).collect();
    let S: Vec<Mat<f64>> = (0..t_len)
        .map(|_| rand_spd(rng, du, 1.0 / du as f64, 0.2))
        .collect();
    let P = S.iter().map(spd_inverse).collect();
    (LinGaussPolicy::new(K, k, S).expect("valid policy"), P)
}

pub fn random_problem(seed: u64, t_len: usize, dx: usize, du: usize) -> Problem {
    let mut r = rng(seed);
    let dynamics = random_dynamics(&mut r, t_len, dx, du);
    let cost = random_cost(&mut r, t_len, dx + du);
    let (prev, prev_precision) = random_policy(&mut r, t_len, dx, du);
    Problem {
        dynamics,
        cost,
        prev,
        prev_precision,
    }
}

// ---------------------------------------------------------------------------------------------
// Our own dense linear algebra (plain loops).

/// Lower Cholesky factor `L` with `A = L Lᵀ`, or `None` if `A` is not positive definite.
pub fn chol_lower(a: &Mat<f64>) -> Option<Mat<f64>> {
    let n = a.nrows();
    let mut l = Mat::zeros(n, n);
    for j in 0..n {
        let mut d = a[(j, j)];
        for p in 0..j {
            d -= l[(j, p)] * l[(j, p)];
        }
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let d = d.sqrt();
        l[(j, j)] = d;
        for i in j + 1..n {
            let mut s = a[(i, j)];
            for p in 0..j {
                s -= l[(i, p)] * l[(j, p)];
            }
            l[(i, j)] = s / d;
        }
    }
    Some(l)
}

/// Solves `A X = B` for SPD `A` by our Cholesky.
pub fn spd_solve(a: &Mat<f64>, b: &Mat<f64>) -> Mat<f64> {
    let l = chol_lower(a).expect("SPD system");
    let (n, m) = (b.nrows(), b.ncols());
    let mut x = b.clone();
    for c in 0..m {
        // L y = b
        for i in 0..n {
            let mut s = x[(i, c)];
            for p in 0..i {
                s -= l[(i, p)] * x[(p, c)];
            }
            x[(i, c)] = s / l[(i, i)];
        }
        // Lᵀ x = y
        for i in (0..n).rev() {
            let mut s = x[(i, c)];
            for p in i + 1..n {
                s -= l[(p, i)] * x[(p, c)];
            }
            x[(i, c)] = s / l[(i, i)];
        }
    }
    x
}

pub fn spd_solve_col(a: &Mat<f64>, b: &Col<f64>) -> Col<f64> {
    let bm = Mat::from_fn(b.nrows(), 1, |i, _| b[i]);
    let x = spd_solve(a, &bm);
    Col::from_fn(b.nrows(), |i| x[(i, 0)])
}

pub fn spd_inverse(a: &Mat<f64>) -> Mat<f64> {
    let n = a.nrows();
    let mut inv = spd_solve(a, &Mat::identity(n, n));
    symmetrize(&mut inv);
    inv
}

pub fn symmetrize(a: &mut Mat<f64>) {
    for j in 0..a.ncols() {
        for i in 0..j {
            let m = 0.5 * (a[(i, j)] + a[(j, i)]);
            a[(i, j)] = m;
            a[(j, i)] = m;
        }
    }
}

/// Smallest eigenvalue of a symmetric matrix by bisection on Sylvester's inertia (LDLᵀ pivots),
/// our own (small matrices only).
pub fn min_eigenvalue(a: &Mat<f64>) -> f64 {
    let n = a.nrows();
    let bound: f64 = (0..n)
        .map(|i| (0..n).map(|j| a[(i, j)].abs()).sum::<f64>())
        .fold(0.0, f64::max);
    // count of eigenvalues < s, by Gaussian elimination of A − sI without pivoting.
    let below = |s: f64| -> usize {
        let mut m = Mat::from_fn(n, n, |i, j| a[(i, j)] - if i == j { s } else { 0.0 });
        let mut count = 0;
        for k in 0..n {
            let mut p = m[(k, k)];
            if p == 0.0 {
                p = -1e-300;
            }
            if p < 0.0 {
                count += 1;
            }
            for i in k + 1..n {
                let f = m[(i, k)] / p;
                for j in k + 1..n {
                    m[(i, j)] -= f * m[(k, j)];
                }
            }
        }
        count
    };
    let (mut lo, mut hi) = (-bound - 1.0, bound + 1.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if below(mid) >= 1 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    0.5 * (lo + hi)
}

pub fn sub(m: MatRef<'_, f64>, r0: usize, c0: usize, r: usize, c: usize) -> Mat<f64> {
    Mat::from_fn(r, c, |i, j| m[(r0 + i, c0 + j)])
}

pub fn mat_mul(a: &Mat<f64>, b: &Mat<f64>) -> Mat<f64> {
    assert_eq!(a.ncols(), b.nrows());
    Mat::from_fn(a.nrows(), b.ncols(), |i, j| {
        (0..a.ncols()).map(|l| a[(i, l)] * b[(l, j)]).sum()
    })
}

pub fn mat_vec(a: &Mat<f64>, x: &Col<f64>) -> Col<f64> {
    Col::from_fn(a.nrows(), |i| {
        (0..a.ncols()).map(|l| a[(i, l)] * x[l]).sum()
    })
}

pub fn transpose(a: &Mat<f64>) -> Mat<f64> {
    Mat::from_fn(a.ncols(), a.nrows(), |i, j| a[(j, i)])
}

// ---------------------------------------------------------------------------------------------
// Independent LQR recursions.

/// Per-step result of an independent backward recursion.
pub struct Recursion {
    pub K: Vec<Mat<f64>>,
    pub k: Vec<Col<f64>>,
    /// The action block of the Q-function the gains were computed from.
    pub Quu: Vec<Mat<f64>>,
}

/// `Q_t = Cm_t + Fmᵀ V Fm`, `q_t = cv_t + Fmᵀ (v + V fv)` (the `t = T−1` slice of the dynamics
/// meets `V_T = 0` and contributes nothing).
fn q_function(
    dynamics: &LinGaussDynamics,
    t: usize,
    cm: &Mat<f64>,
    cv: &Col<f64>,
    V: &Mat<f64>,
    v: &Col<f64>,
) -> (Mat<f64>, Col<f64>) {
    let fm = dynamics.fm(t).to_owned();
    let fv = dynamics.fv(t).to_owned();
    let fmT = transpose(&fm);
    let mut Q = cm + &mat_mul(&fmT, &mat_mul(V, &fm));
    symmetrize(&mut Q);
    let w = v + &mat_vec(V, &fv);
    let q = cv + &mat_vec(&fmT, &w);
    (Q, q)
}

/// The finite-horizon discrete-time LQR (Riccati) recursion on the mean dynamics for the cost
/// `c_t(y) = cvᵀy + ½ yᵀ Cm y`: `K = −Q_uu⁻¹Q_ux`, `k = −Q_uu⁻¹q_u`, `V = Q_xx + Q_xu K`,
/// `v = q_x + Q_xu k`.
pub fn riccati(dynamics: &LinGaussDynamics, cm: &[Mat<f64>], cv: &[Col<f64>]) -> Recursion {
    let t_len = cm.len();
    let dx = dynamics.dx();
    let n = cm[0].nrows();
    let du = n - dx;
    let mut V = Mat::<f64>::zeros(dx, dx);
    let mut v = Col::<f64>::zeros(dx);
    let mut out = Recursion {
        K: vec![Mat::zeros(du, dx); t_len],
        k: vec![Col::zeros(du); t_len],
        Quu: vec![Mat::zeros(du, du); t_len],
    };
    for t in (0..t_len).rev() {
        let (Q, q) = q_function(dynamics, t, &cm[t], &cv[t], &V, &v);
        let Quu = sub(Q.as_ref(), dx, dx, du, du);
        let Qux = sub(Q.as_ref(), dx, 0, du, dx);
        let Qxu = sub(Q.as_ref(), 0, dx, dx, du);
        let qu = Col::from_fn(du, |i| q[dx + i]);
        let K = -spd_solve(&Quu, &Qux);
        let k = -spd_solve_col(&Quu, &qu);
        V = sub(Q.as_ref(), 0, 0, dx, dx) + mat_mul(&Qxu, &K);
        symmetrize(&mut V);
        v = Col::from_fn(dx, |i| q[i]) + mat_vec(&Qxu, &k);
        out.K[t] = K;
        out.k[t] = k;
        out.Quu[t] = Quu;
    }
    out
}

/// The raw cost matrices of a [`QuadraticCost`].
pub fn raw_cost(cost: &QuadraticCost) -> (Vec<Mat<f64>>, Vec<Col<f64>>) {
    let t_len = cost.horizon();
    (
        (0..t_len).map(|t| cost.cm(t).to_owned()).collect(),
        (0..t_len).map(|t| cost.cv(t).to_owned()).collect(),
    )
}

/// The trajectory-level augmented cost with `ν = 0`: `Cm/η + PKLm`, `cv/η + PKLv`, where
/// `½ yᵀ PKLm y + yᵀ PKLv` is `−log p̄(u|x)` up to a constant.
pub fn augmented_cost(p: &Problem, eta: f64) -> (Vec<Mat<f64>>, Vec<Col<f64>>) {
    let (dx, du) = (p.dx(), p.du());
    let n = dx + du;
    let mut cms = Vec::new();
    let mut cvs = Vec::new();
    for t in 0..p.horizon() {
        let Kb = p.prev.gain(t).to_owned();
        let kb = p.prev.offset(t).to_owned();
        let P = &p.prev_precision[t];
        let PK = mat_mul(P, &Kb);
        let KtPK = mat_mul(&transpose(&Kb), &PK);
        let Pk = mat_vec(P, &kb);
        let KtPk = mat_vec(&transpose(&Kb), &Pk);
        let cm = p.cost.cm(t);
        let cv = p.cost.cv(t);
        let mut m = Mat::from_fn(n, n, |i, j| {
            let pkl = match (i < dx, j < dx) {
                (true, true) => KtPK[(i, j)],
                (true, false) => -PK[(j - dx, i)],
                (false, true) => -PK[(i - dx, j)],
                (false, false) => P[(i - dx, j - dx)],
            };
            cm[(i, j)] / eta + pkl
        });
        symmetrize(&mut m);
        let c = Col::from_fn(n, |i| {
            let pkl = if i < dx { KtPk[i] } else { -Pk[i - dx] };
            cv[i] / eta + pkl
        });
        cms.push(m);
        cvs.push(c);
    }
    (cms, cvs)
}

/// The per-step pass written out independently (paper appendix 8.1): raw cost-to-go of the new
/// policy, `M = Q_uu/η_t + P̄`, `K = −M⁻¹(Q_ux/η_t − P̄K̄)`, `k = −M⁻¹(q_u/η_t − P̄k̄)`,
/// `V = Q_xx + KᵀQ_uuK + Q_xuK + KᵀQ_ux`, `v = q_x + Kᵀq_u + KᵀQ_uu k + Q_xu k`.
/// Returns gains, offsets and `M` (the new precision) per step.
pub fn per_step_recursion(p: &Problem, eta: &[f64]) -> Recursion {
    let (t_len, dx, du) = (p.horizon(), p.dx(), p.du());
    let (cm, cv) = raw_cost(&p.cost);
    let mut V = Mat::<f64>::zeros(dx, dx);
    let mut v = Col::<f64>::zeros(dx);
    let mut out = Recursion {
        K: vec![Mat::zeros(du, dx); t_len],
        k: vec![Col::zeros(du); t_len],
        Quu: vec![Mat::zeros(du, du); t_len],
    };
    for t in (0..t_len).rev() {
        let (Q, q) = q_function(&p.dynamics, t, &cm[t], &cv[t], &V, &v);
        let Quu = sub(Q.as_ref(), dx, dx, du, du);
        let Qux = sub(Q.as_ref(), dx, 0, du, dx);
        let Qxu = sub(Q.as_ref(), 0, dx, dx, du);
        let qu = Col::from_fn(du, |i| q[dx + i]);
        let qx = Col::from_fn(dx, |i| q[i]);
        let P = &p.prev_precision[t];
        let Kb = p.prev.gain(t).to_owned();
        let kb = p.prev.offset(t).to_owned();
        let r = 1.0 / eta[t];
        let mut M = Mat::from_fn(du, du, |i, j| r * Quu[(i, j)] + P[(i, j)]);
        symmetrize(&mut M);
        let G = Mat::from_fn(du, dx, |i, j| r * Qux[(i, j)]) - mat_mul(P, &Kb);
        let g = Col::from_fn(du, |i| r * qu[i]) - mat_vec(P, &kb);
        let K = -spd_solve(&M, &G);
        let k = -spd_solve_col(&M, &g);
        let Kt = transpose(&K);
        V = sub(Q.as_ref(), 0, 0, dx, dx)
            + mat_mul(&Kt, &mat_mul(&Quu, &K))
            + mat_mul(&Qxu, &K)
            + mat_mul(&Kt, &Qux);
        symmetrize(&mut V);
        v = qx + mat_vec(&Kt, &qu) + mat_vec(&Kt, &mat_vec(&Quu, &k)) + mat_vec(&Qxu, &k);
        out.K[t] = K;
        out.k[t] = k;
        out.Quu[t] = M;
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Comparisons and checks.

/// `max |a − b| / max |b|` elementwise (absolute when `b` is zero).
pub fn rel_err(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> f64 {
    assert_eq!((a.nrows(), a.ncols()), (b.nrows(), b.ncols()), "shapes");
    let mut diff = 0.0_f64;
    let mut scale = 0.0_f64;
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            diff = diff.max((a[(i, j)] - b[(i, j)]).abs());
            scale = scale.max(b[(i, j)].abs());
        }
    }
    if diff.is_nan() {
        return f64::INFINITY;
    }
    if scale == 0.0 {
        diff
    } else {
        diff / scale
    }
}

pub fn rel_err_col(a: faer::ColRef<'_, f64>, b: faer::ColRef<'_, f64>) -> f64 {
    rel_err(a.as_mat(), b.as_mat())
}

/// Relative difference of two scalars against `max(|a|, |b|, floor)`.
pub fn rel_diff(a: f64, b: f64, floor: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(floor)
}

fn mat_finite(m: MatRef<'_, f64>) -> bool {
    (0..m.ncols()).all(|j| (0..m.nrows()).all(|i| m[(i, j)].is_finite()))
}

/// Panics unless every entry of every `K_t`, `k_t`, `Σ_t`, its factor and precision is finite.
pub fn assert_policy_finite(what: &str, p: &LinGaussPolicy) {
    for t in 0..p.horizon() {
        assert!(mat_finite(p.gain(t)), "{what}: K[{t}] not finite");
        assert!(
            mat_finite(p.offset(t).as_mat()),
            "{what}: k[{t}] not finite"
        );
        assert!(mat_finite(p.covar(t)), "{what}: Σ[{t}] not finite");
        assert!(mat_finite(p.chol(t)), "{what}: chol[{t}] not finite");
        assert!(
            mat_finite(p.precision(t)),
            "{what}: precision[{t}] not finite"
        );
    }
}

/// Short name of an error variant, for messages.
pub fn variant(e: &KlLqrError) -> &'static str {
    match e {
        KlLqrError::Input(_) => "Input",
        KlLqrError::NoPositiveDefiniteSolution { .. } => "NoPositiveDefiniteSolution",
        KlLqrError::NonFinite { .. } => "NonFinite",
        KlLqrError::ReferenceT0Failure => "ReferenceT0Failure",
        KlLqrError::NonFiniteDiagnostic { .. } => "NonFiniteDiagnostic",
    }
}
