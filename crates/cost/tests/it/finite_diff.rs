//! Analytic derivatives vs central differences.
//!
//! * A seeded sweep over every cost term (action, state and waypoint in both loss shapes,
//!   bilinear, time-weighted, sum) and random sizes: `lx`, `lu` against differences of `l`;
//!   `lxx`, `luu`, `lux` against differences of `lx` / `lu`, both ways for the mixed block.
//! * A proptest over the loss kernel with random residual Jacobians and second derivatives.

use cost::{
    CostAction, CostBilinear, CostConfig, CostFunction, CostState, CostSum, CostTimeWeighted,
    CostWaypoint, LogHessian, Loss, LossShape, LossWorkspace, Ramp, Waypoint, WeightedCost,
};
use faer::{Col, Mat};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::common::{assert_fd, flat_mat};

const H: f64 = 1e-5;
const TOL: f64 = 1e-6;

fn uniform_vec(rng: &mut ChaCha8Rng, n: usize, lo: f64, hi: f64) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(lo..hi)).collect()
}

fn random_ramp(rng: &mut ChaCha8Rng) -> Ramp {
    [
        Ramp::Constant,
        Ramp::Linear,
        Ramp::Quadratic,
        Ramp::FinalOnly,
    ][rng.random_range(0..4)]
}

fn random_loss(rng: &mut ChaCha8Rng, shape: LossShape) -> Loss {
    Loss {
        shape,
        l1: rng.random_range(0.0..1.0),
        l2: rng.random_range(0.0..2.0),
        alpha: rng.random_range(1e-2..0.5),
        log_hessian: LogHessian::Exact,
    }
}

fn random_indices(rng: &mut ChaCha8Rng, dx: usize) -> Option<Vec<usize>> {
    if rng.random_bool(0.25) {
        return None; // all of x
    }
    let n = rng.random_range(1..=dx + 1); // may repeat an index
    Some((0..n).map(|_| rng.random_range(0..dx)).collect())
}

fn terms(rng: &mut ChaCha8Rng, t_len: usize, dx: usize, du: usize) -> Vec<(String, CostConfig)> {
    let mut out: Vec<(String, CostConfig)> = Vec::new();
    out.push((
        "action".into(),
        CostAction {
            wu: uniform_vec(rng, du, 0.0, 2.0),
        }
        .into(),
    ));
    for shape in [LossShape::L1L2, LossShape::LogL2] {
        let indices = random_indices(rng, dx);
        let dd = indices.as_ref().map_or(dx, |v| v.len());
        out.push((
            format!("state {shape:?}"),
            CostState {
                indices,
                target: uniform_vec(rng, dd, -1.0, 1.0),
                wp: uniform_vec(rng, dd, 0.1, 2.0),
                ramp: random_ramp(rng),
                wp_final_multiplier: rng.random_range(0.5..3.0),
                loss: random_loss(rng, shape),
            }
            .into(),
        ));
        let indices = random_indices(rng, dx);
        let dd = indices.as_ref().map_or(dx, |v| v.len());
        let mut t = 0;
        let waypoints = (0..rng.random_range(1..4))
            .map(|_| {
                t += rng.random_range(1..4);
                Waypoint {
                    t: t - 1,
                    target: uniform_vec(rng, dd, -1.0, 1.0),
                }
            })
            .collect();
        out.push((
            format!("waypoint {shape:?}"),
            CostWaypoint {
                indices,
                waypoints,
                wp: uniform_vec(rng, dd, 0.1, 2.0),
                ramp: random_ramp(rng),
                wp_final_multiplier: rng.random_range(0.5..3.0),
                loss: random_loss(rng, shape),
            }
            .into(),
        ));
    }
    out.push((
        "bilinear".into(),
        CostBilinear {
            S: (0..t_len)
                .map(|_| (0..du).map(|_| uniform_vec(rng, dx, -1.0, 1.0)).collect())
                .collect(),
            target: uniform_vec(rng, dx, -1.0, 1.0),
        }
        .into(),
    ));
    let inner = out[2].1.clone(); // the log-shape state term
    out.push((
        "time_weighted(state log)".into(),
        CostTimeWeighted {
            ramp: random_ramp(rng),
            wp_final_multiplier: rng.random_range(0.5..3.0),
            cost: Box::new(inner),
        }
        .into(),
    ));
    let sum = CostSum {
        terms: out
            .iter()
            .map(|(_, c)| WeightedCost {
                weight: rng.random_range(-1.0..2.0),
                cost: c.clone(),
            })
            .collect(),
    };
    out.push(("sum".into(), sum.into()));
    out
}

/// Central differences of `cost` at (x, u), step by step, compared with its analytic
/// derivatives; also checks that perturbing step t changes no other step.
fn check_term(what: &str, cost: &dyn CostFunction, x: &Mat<f64>, u: &Mat<f64>) {
    let (t_len, dx, du) = (x.nrows(), x.ncols(), u.ncols());
    let d0 = cost.eval(x.as_ref(), u.as_ref()).unwrap();
    for t in 0..t_len {
        let mut g_x = vec![0.0; dx];
        let mut lxx_fd = Mat::<f64>::zeros(dx, dx);
        let mut lux_fd = Mat::<f64>::zeros(du, dx);
        for i in 0..dx {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[(t, i)] += H;
            xm[(t, i)] -= H;
            let dp = cost.eval(xp.as_ref(), u.as_ref()).unwrap();
            let dm = cost.eval(xm.as_ref(), u.as_ref()).unwrap();
            g_x[i] = (dp.l()[t] - dm.l()[t]) / (2.0 * H);
            for a in 0..dx {
                lxx_fd[(a, i)] = (dp.lx(t)[a] - dm.lx(t)[a]) / (2.0 * H);
            }
            for j in 0..du {
                lux_fd[(j, i)] = (dp.lu(t)[j] - dm.lu(t)[j]) / (2.0 * H);
            }
            for s in (0..t_len).filter(|&s| s != t) {
                assert_eq!(dp.l()[s], d0.l()[s], "{what}: x_{t} changed l at step {s}");
            }
        }
        let mut g_u = vec![0.0; du];
        let mut luu_fd = Mat::<f64>::zeros(du, du);
        let mut lxu_fd = Mat::<f64>::zeros(du, dx); // ∂lx/∂u, transposed into lux layout
        for j in 0..du {
            let (mut up, mut um) = (u.clone(), u.clone());
            up[(t, j)] += H;
            um[(t, j)] -= H;
            let dp = cost.eval(x.as_ref(), up.as_ref()).unwrap();
            let dm = cost.eval(x.as_ref(), um.as_ref()).unwrap();
            g_u[j] = (dp.l()[t] - dm.l()[t]) / (2.0 * H);
            for b in 0..du {
                luu_fd[(b, j)] = (dp.lu(t)[b] - dm.lu(t)[b]) / (2.0 * H);
            }
            for a in 0..dx {
                lxu_fd[(j, a)] = (dp.lx(t)[a] - dm.lx(t)[a]) / (2.0 * H);
            }
        }
        let col = |c: faer::ColRef<'_, f64>| (0..c.nrows()).map(|i| c[i]).collect::<Vec<_>>();
        let w = |s: &str| format!("{what} t={t} {s}");
        assert_fd(&w("lx"), &col(d0.lx(t)), &g_x, TOL);
        assert_fd(&w("lu"), &col(d0.lu(t)), &g_u, TOL);
        assert_fd(
            &w("lxx"),
            &flat_mat(d0.lxx(t)),
            &flat_mat(lxx_fd.as_ref()),
            TOL,
        );
        assert_fd(
            &w("luu"),
            &flat_mat(d0.luu(t)),
            &flat_mat(luu_fd.as_ref()),
            TOL,
        );
        assert_fd(
            &w("lux = ∂lu/∂x"),
            &flat_mat(d0.lux(t)),
            &flat_mat(lux_fd.as_ref()),
            TOL,
        );
        assert_fd(
            &w("lux = (∂lx/∂u)ᵀ"),
            &flat_mat(d0.lux(t)),
            &flat_mat(lxu_fd.as_ref()),
            TOL,
        );
    }
}

#[test]
fn every_term_matches_finite_differences() {
    let mut n_terms = 0;
    for seed in 0..16u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let t_len = rng.random_range(1..6);
        let dx = rng.random_range(1..5);
        let du = rng.random_range(1..4);
        let x = Mat::from_fn(t_len, dx, |_, _| rng.random_range(-1.5..1.5));
        let u = Mat::from_fn(t_len, du, |_, _| rng.random_range(-1.5..1.5));
        for (name, c) in terms(&mut rng, t_len, dx, du) {
            check_term(&format!("seed {seed} {name}"), &c, &x, &u);
            n_terms += 1;
        }
    }
    assert_eq!(n_terms, 16 * 8);
}

/// Loss on the quadratic residual model `d(x) = d0 + Jd x + ½ [xᵀ Jdd_i x]_i`, evaluated by
/// `Loss::eval_step` with the model's Jacobian at x.
fn model(
    loss: &Loss,
    wp: &[f64],
    d0: &[f64],
    jd: &Mat<f64>,
    jdd: &[Mat<f64>],
    x: &[f64],
) -> (f64, Vec<f64>, Mat<f64>, LossWorkspace) {
    let (dd, dx) = (d0.len(), x.len());
    let d: Vec<f64> = (0..dd)
        .map(|i| {
            let mut v = d0[i];
            for a in 0..dx {
                v += jd[(i, a)] * x[a];
                for b in 0..dx {
                    v += 0.5 * x[a] * jdd[i][(a, b)] * x[b];
                }
            }
            v
        })
        .collect();
    let j = Mat::from_fn(dd, dx, |i, b| {
        jd[(i, b)]
            + 0.5
                * (0..dx)
                    .map(|a| x[a] * (jdd[i][(a, b)] + jdd[i][(b, a)]))
                    .sum::<f64>()
    });
    let mut lx = Col::zeros(dx);
    let mut lxx = Mat::zeros(dx, dx);
    let mut ws = LossWorkspace::new(dd, dx);
    let l = loss
        .eval_step(
            wp,
            &d,
            j.as_ref(),
            Some(jdd),
            lx.as_mut(),
            lxx.as_mut(),
            &mut ws,
        )
        .unwrap();
    (l, (0..dx).map(|a| lx[a]).collect(), lxx, ws)
}

/// `(wp[Dd], d0[Dd], Jd[Dd·Dx], Jdd[Dd·Dx·Dx], Dx, l1, l2, alpha, log shape?)`.
type LossCase = (
    Vec<f64>,
    Vec<f64>,
    Vec<f64>,
    Vec<f64>,
    usize,
    f64,
    f64,
    f64,
    bool,
);

fn loss_case() -> impl Strategy<Value = LossCase> {
    (1usize..4, 1usize..4).prop_flat_map(|(dd, dx)| {
        (
            proptest::collection::vec(0.0..2.0f64, dd),
            proptest::collection::vec(-2.0..2.0f64, dd),
            proptest::collection::vec(-1.0..1.0f64, dd * dx),
            proptest::collection::vec(-1.0..1.0f64, dd * dx * dx),
            Just(dx),
            0.0..1.0f64,
            0.0..2.0f64,
            1e-2..1.0f64,
            any::<bool>(),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 48,
        // Fixed seed: the same cases on every run (failures still shrink and persist).
        rng_seed: proptest::test_runner::RngSeed::Fixed(20_261_214),
        ..ProptestConfig::default()
    })]

    /// Chain rule through `Jd`, `Jdd` for both shapes vs central differences; the reference
    /// log Hessian differs from the exact one by exactly `l1/q² (Jdᵀs)(Jdᵀs)ᵀ`; with `wp = 1`
    /// the sqrt shape is paper Eq. 8.
    #[test]
    fn loss_chain_rule_matches_finite_differences(
        (wp, d0, jd, jdd, dx, l1, l2, alpha, log) in loss_case()
    ) {
        let dd = wp.len();
        let jd = Mat::from_fn(dd, dx, |i, a| jd[i * dx + a]);
        let jdd: Vec<Mat<f64>> = (0..dd)
            .map(|i| Mat::from_fn(dx, dx, |a, b| jdd[(i * dx + a) * dx + b]))
            .collect();
        let loss = if log {
            Loss::logl2(l1, l2, alpha, LogHessian::Exact)
        } else {
            Loss::l1l2(l1, l2, alpha)
        };
        let x0 = vec![0.0; dx];
        let (_, g0, h0, _) = model(&loss, &wp, &d0, &jd, &jdd, &x0);
        let mut g_fd = vec![0.0; dx];
        let mut h_fd = Mat::<f64>::zeros(dx, dx);
        for a in 0..dx {
            let (mut xp, mut xm) = (x0.clone(), x0.clone());
            xp[a] += H;
            xm[a] -= H;
            let (lp, gp, _, _) = model(&loss, &wp, &d0, &jd, &jdd, &xp);
            let (lm, gm, _, _) = model(&loss, &wp, &d0, &jd, &jdd, &xm);
            g_fd[a] = (lp - lm) / (2.0 * H);
            for b in 0..dx {
                h_fd[(b, a)] = (gp[b] - gm[b]) / (2.0 * H);
            }
        }
        assert_fd("lx", &g0, &g_fd, TOL);
        assert_fd("lxx", &flat_mat(h0.as_ref()), &flat_mat(h_fd.as_ref()), TOL);

        // reference log Hessian = exact + l1/q² v vᵀ with v = Jdᵀ s, s = wp² d
        let q = alpha + (0..dd).map(|i| (wp[i] * d0[i]).powi(2)).sum::<f64>();
        let v: Vec<f64> = (0..dx)
            .map(|a| (0..dd).map(|i| jd[(i, a)] * wp[i] * wp[i] * d0[i]).sum())
            .collect();
        let exact = Loss::logl2(l1, l2, alpha, LogHessian::Exact);
        let refm = Loss::logl2(l1, l2, alpha, LogHessian::Reference);
        let (le, ge, he, _) = model(&exact, &wp, &d0, &jd, &jdd, &x0);
        let (lr, gr, hr, _) = model(&refm, &wp, &d0, &jd, &jdd, &x0);
        prop_assert_eq!(le, lr);
        prop_assert_eq!(ge, gr);
        let predicted: Vec<f64> = (0..dx * dx)
            .map(|k| he[(k / dx, k % dx)] + l1 / (q * q) * v[k / dx] * v[k % dx])
            .collect();
        assert_fd("reference log Hessian", &flat_mat(hr.as_ref()), &predicted, 1e-12);

        // paper Eq. 8 at wp = 1: ½ α‖z‖² + β √(γ + ‖z‖²)
        let ones = vec![1.0; dd];
        let (l8, _, _, _) = model(&Loss::l1l2(l1, l2, alpha), &ones, &d0, &jd, &jdd, &x0);
        let z2: f64 = d0.iter().map(|z| z * z).sum();
        let eq8 = 0.5 * l2 * z2 + l1 * (alpha + z2).sqrt();
        prop_assert!((l8 - eq8).abs() <= 1e-12 * (1.0 + eq8.abs()));
    }
}
