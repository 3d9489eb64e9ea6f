#![allow(non_snake_case)]
//! Properties of the Gaussian machinery on random inputs drawn by `lingauss::strategies`:
//! KL(p‖p) = 0, KL ≥ 0, the two KL formulas agree under the new marginal, the noise replay
//! reproduces noiseless rollouts, the Laplace cost and ĉ agree at zero noise, the cost expansion
//! recovers an exactly quadratic cost and does not depend on sample order.

use faer::{Col, Mat};
use lingauss::strategies;
use lingauss::{
    approximated_cost, estimate_cost, expand_cost, feedforward_controls, forward, replay_controls,
    traj_distr_kl, traj_distr_kl_alt, CHatStart, CostDerivatives, LinGaussDynamics, LinGaussPolicy,
    QuadraticCost, TrajectorySamples,
};
use proptest::prelude::*;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

fn sizes() -> impl Strategy<Value = (usize, usize, usize)> {
    (1usize..6, 1usize..5, 1usize..4)
}

fn policy_pair_and_dynamics(
) -> impl Strategy<Value = (LinGaussPolicy, LinGaussPolicy, LinGaussDynamics)> {
    sizes().prop_flat_map(|(t, dx, du)| {
        (
            strategies::policy(t, dx, du),
            strategies::policy(t, dx, du),
            strategies::dynamics(t, dx, du),
        )
    })
}

/// Rolls `policy` through the mean dynamics from x0mu with the given noise (what ĉ replays).
fn noiseless_rollout(
    policy: &LinGaussPolicy,
    dynamics: &LinGaussDynamics,
    noise: &[Mat<f64>],
) -> TrajectorySamples {
    let (t_len, dx, du) = (policy.horizon(), policy.dx(), policy.du());
    let mut X = Vec::new();
    let mut U = Vec::new();
    for e in noise {
        let mut x = dynamics.x0mu().to_owned();
        let (mut xs, mut us) = (Mat::zeros(t_len, dx), Mat::zeros(t_len, du));
        for t in 0..t_len {
            let u = policy.act(t, x.as_ref(), e.row(t).transpose()).unwrap();
            for i in 0..dx {
                xs[(t, i)] = x[i];
            }
            for i in 0..du {
                us[(t, i)] = u[i];
            }
            let y = Col::from_fn(dx + du, |i| if i < dx { x[i] } else { u[i - dx] });
            x = dynamics.fm(t) * &y + dynamics.fv(t);
        }
        X.push(xs);
        U.push(us);
    }
    TrajectorySamples::new(X, U, Some(noise.to_vec()), None).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 48,
        // Fixed seed: the same cases on every run (failures still shrink and persist).
        rng_seed: proptest::test_runner::RngSeed::Fixed(20_261_214),
        ..ProptestConfig::default()
    })]

    #[test]
    fn kl_of_a_policy_with_itself_is_zero((p, _q, d) in policy_pair_and_dynamics()) {
        let m = forward(&p, &d).unwrap();
        let kl = traj_distr_kl(&m, &p, &p).unwrap();
        let alt = traj_distr_kl_alt(&m, &p, &p).unwrap();
        for t in 0..p.horizon() {
            prop_assert!(kl.per_t[t].abs() < 1e-9, "kl[{}] = {}", t, kl.per_t[t]);
            prop_assert!(alt.per_t[t].abs() < 1e-9, "kl_alt[{}] = {}", t, alt.per_t[t]);
        }
    }

    #[test]
    fn kl_is_nonnegative_and_both_formulas_agree_under_the_new_marginal((p, q, d) in policy_pair_and_dynamics()) {
        let m = forward(&p, &d).unwrap();
        let kl = traj_distr_kl(&m, &p, &q).unwrap();
        let alt = traj_distr_kl_alt(&m, &p, &q).unwrap();
        let mut sum = 0.0;
        for t in 0..p.horizon() {
            prop_assert!(kl.per_t[t] >= 0.0);
            prop_assert!(close(kl.per_t[t], alt.per_t[t], 1e-8), "t = {}: {} vs {}", t, kl.per_t[t], alt.per_t[t]);
            sum += kl.per_t[t];
        }
        prop_assert!(close(kl.total, sum, 1e-12));
        prop_assert!(close(kl.total, alt.total, 1e-8));
        // Different random policies: the KL is positive somewhere.
        prop_assert!(kl.total > 0.0);
    }

    #[test]
    fn replay_reproduces_noiseless_rollouts(
        (p, q, d, noise) in sizes().prop_flat_map(|(t, dx, du)| (
            strategies::policy(t, dx, du),
            strategies::policy(t, dx, du),
            strategies::dynamics(t, dx, du),
            proptest::collection::vec(strategies::matrix(t, du, -2.0, 2.0), 1..4),
        )),
        cost_seed in any::<u64>(),
    ) {
        let s = noiseless_rollout(&p, &d, &noise);
        let (t_len, dx, du) = (p.horizon(), p.dx(), p.du());
        // Controls at the sample's own states under the sampling policy = the recorded actions.
        let u = replay_controls(&s, &p).unwrap();
        let ff = feedforward_controls(&s, &q).unwrap();
        let uq = replay_controls(&s, &q).unwrap();
        for n in 0..s.len() {
            for t in 0..t_len {
                // u_q = K_q x + (k_q + cholᵀ ε): the feedforward replay plus the feedback term.
                let fb = q.gain(t) * s.state(n, t).transpose();
                for i in 0..du {
                    prop_assert!(close(u[n][(t, i)], s.u(n)[(t, i)], 1e-12));
                    prop_assert!(close(uq[n][(t, i)], ff[n][(t, i)] + fb[i], 1e-12));
                }
            }
        }
        // ĉ's replayed trajectories are exactly these rollouts.
        let nxu = dx + du;
        let cost = QuadraticCost::new(
            (0..t_len).map(|t| (cost_seed % 7) as f64 * 0.1 + t as f64).collect(),
            (0..t_len).map(|_| Col::from_fn(nxu, |i| 0.1 * i as f64)).collect(),
            (0..t_len).map(|_| Mat::from_fn(nxu, nxu, |i, j| if i == j { 1.0 } else { 0.0 })).collect(),
        ).unwrap();
        let ac = approximated_cost(&s, &p, &d, &cost, CHatStart::X0Mu).unwrap();
        let ac_own = approximated_cost(&s, &p, &d, &cost, CHatStart::SampleX0).unwrap();
        for n in 0..s.len() {
            for t in 0..t_len {
                for i in 0..nxu {
                    let want = if i < dx { s.x(n)[(t, i)] } else { s.u(n)[(t, i - dx)] };
                    prop_assert!(close(ac.mu_all[n][(t, i)], want, 1e-10));
                    // The rollouts start at x0mu, so both starts coincide here.
                    prop_assert!(close(ac_own.mu_all[n][(t, i)], want, 1e-10));
                }
            }
        }
    }

    #[test]
    fn laplace_cost_equals_zero_noise_replay_plus_trace(
        (p, d, cost) in sizes().prop_flat_map(|(t, dx, du)| (
            strategies::policy(t, dx, du),
            strategies::dynamics(t, dx, du),
            strategies::quadratic_cost(t, dx + du),
        )),
    ) {
        let (t_len, dx, du) = (p.horizon(), p.dx(), p.du());
        let s = noiseless_rollout(&p, &d, &[Mat::zeros(t_len, du)]);
        let m = forward(&p, &d).unwrap();
        let lap = estimate_cost(&m, &cost).unwrap();
        let ac = approximated_cost(&s, &p, &d, &cost, CHatStart::X0Mu).unwrap();
        for t in 0..t_len {
            let mut tr = 0.0;
            for i in 0..dx + du {
                prop_assert!(close(ac.mu_all[0][(t, i)], m.mu(t)[i], 1e-10));
                for j in 0..dx + du {
                    tr += m.sigma(t)[(i, j)] * cost.cm(t)[(i, j)];
                }
            }
            prop_assert!(close(lap[t], ac.predicted_cost[(0, t)] + 0.5 * tr, 1e-9));
        }
    }

    #[test]
    fn cost_expansion_recovers_a_quadratic_cost_and_ignores_sample_order(
        (s, cost, derivs, perm) in (1usize..5, 1usize..4, 1usize..3, 1usize..6).prop_flat_map(|(t, dx, du, n)| (
            strategies::samples(n, t, dx, du),
            strategies::quadratic_cost(t, dx + du),
            proptest::collection::vec(strategies::cost_derivatives(t, dx, du), n),
            Just((0..n).collect::<Vec<usize>>()).prop_shuffle(),
        )),
    ) {
        let (n, t_len, dx, du) = (s.len(), s.horizon(), s.dx(), s.du());
        let nxu = dx + du;
        // Derivatives of the exact quadratic c(y) at every sample point.
        let exact: Vec<CostDerivatives> = (0..n).map(|k| {
            let (mut l, mut lx, mut lu, mut lxx, mut luu, mut lux) = (vec![], vec![], vec![], vec![], vec![], vec![]);
            for t in 0..t_len {
                let y = Col::from_fn(nxu, |i| if i < dx { s.x(k)[(t, i)] } else { s.u(k)[(t, i - dx)] });
                let cm = cost.cm(t);
                let g = cm * &y + cost.cv(t);
                let quad: f64 = (0..nxu).map(|i| y[i] * (0.5 * (cm * &y)[i] + cost.cv(t)[i])).sum();
                l.push(cost.cc()[t] + quad);
                lx.push(Col::from_fn(dx, |i| g[i]));
                lu.push(Col::from_fn(du, |i| g[dx + i]));
                lxx.push(cm.submatrix(0, 0, dx, dx).to_owned());
                luu.push(cm.submatrix(dx, dx, du, du).to_owned());
                lux.push(cm.submatrix(dx, 0, du, dx).to_owned());
            }
            CostDerivatives::new(l, lx, lu, lxx, luu, lux).unwrap()
        }).collect();
        let ex = expand_cost(&s, &exact).unwrap();
        for t in 0..t_len {
            prop_assert!(close(ex.cost.cc()[t], cost.cc()[t], 1e-9), "cc[{}]", t);
            for i in 0..nxu {
                prop_assert!(close(ex.cost.cv(t)[i], cost.cv(t)[i], 1e-9), "cv[{}][{}]", t, i);
                for j in 0..nxu {
                    prop_assert!(close(ex.cost.cm(t)[(i, j)], cost.cm(t)[(i, j)], 1e-12));
                }
            }
            for k in 0..n {
                prop_assert_eq!(ex.cs[(k, t)], exact[k].l()[t]);
            }
        }
        // Order independence with arbitrary (non-quadratic) derivatives.
        let a = expand_cost(&s, &derivs).unwrap();
        let permuted = |k: usize| perm[k];
        let sp = TrajectorySamples::new(
            (0..n).map(|k| s.x(permuted(k)).to_owned()).collect(),
            (0..n).map(|k| s.u(permuted(k)).to_owned()).collect(),
            None,
            None,
        ).unwrap();
        let dp: Vec<CostDerivatives> = (0..n).map(|k| derivs[permuted(k)].clone()).collect();
        let b = expand_cost(&sp, &dp).unwrap();
        for t in 0..t_len {
            prop_assert!(close(a.cost.cc()[t], b.cost.cc()[t], 1e-12));
            for i in 0..nxu {
                prop_assert!(close(a.cost.cv(t)[i], b.cost.cv(t)[i], 1e-12));
                for j in 0..nxu {
                    prop_assert!(close(a.cost.cm(t)[(i, j)], b.cost.cm(t)[(i, j)], 1e-12));
                }
            }
            for k in 0..n {
                prop_assert_eq!(b.cs[(k, t)], a.cs[(perm[k], t)]);
            }
        }
    }
}
