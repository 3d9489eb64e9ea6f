#![allow(non_snake_case)]
//! Properties of the initial controllers beyond the golden cases: the reference defaults, the
//! analytic one-step limit of `init_lqr`, equivariance under a relabelling of the state, and
//! the `init_pd` `dU < dQ` case the reference crashes on (docs/reference.md §13 row 18), and typed
//! errors on bad layouts and parameters.

use kl_lqr::{init_lqr, init_pd, ActuatedIndices, InitLqrParams, InitPdParams, KlLqrError};
use lingauss::LinGaussError;

/// The input error inside a kl-lqr error.
fn input(e: &KlLqrError) -> &LinGaussError {
    match e {
        KlLqrError::Input(e) => e,
        other => panic!("expected an input error, got {other}"),
    }
}

fn what_of(e: &LinGaussError) -> String {
    e.to_string()
}

#[test]
fn defaults_are_the_reference_ones_and_serde_fills_them() {
    let lqr: InitLqrParams = serde_json::from_str("{}").unwrap();
    assert_eq!(lqr, InitLqrParams::default());
    assert_eq!(
        (
            lqr.init_var,
            lqr.stiffness,
            lqr.stiffness_vel,
            lqr.final_weight
        ),
        (1.0, 1.0, 0.5, 1.0)
    );
    assert!(lqr.init_acc.is_empty() && lqr.init_gains.is_empty() && lqr.indices.is_none());
    let pd: InitPdParams = serde_json::from_str(r#"{"pos_gains": 0.0}"#).unwrap();
    assert_eq!(
        (pd.init_var, pd.pos_gains, pd.vel_gains_mult),
        (10.0, 0.0, 0.01)
    );
    assert!(serde_json::from_str::<InitPdParams>(r#"{"pos_gain": 1.0}"#).is_err());
    let text = serde_json::to_string(&InitPdParams {
        indices: Some(ActuatedIndices::contiguous(2)),
        ..pd
    })
    .unwrap();
    let back: InitPdParams = serde_json::from_str(&text).unwrap();
    assert_eq!(
        back.indices,
        Some(ActuatedIndices {
            positions: vec![0, 1],
            velocities: vec![2, 3]
        })
    );
}

#[test]
fn one_step_lqr_is_the_pure_cost_minimiser() {
    // T = 1: Q = final_weight·L, no dynamics term; L is diagonal and its action part of l is 0,
    // so K = 0, k = 0 and Σ = init_var/final_weight · I.
    let params = InitLqrParams {
        init_var: 2.0,
        final_weight: 4.0,
        ..InitLqrParams::default()
    };
    let p = init_lqr(&params, &[0.3, -0.2, 0.1, 0.7, 5.0], 2, 0.05, 1).unwrap();
    for i in 0..2 {
        assert_eq!(p.offset(0)[i], 0.0);
        for j in 0..5 {
            assert_eq!(p.gain(0)[(i, j)], 0.0);
        }
        for j in 0..2 {
            let want = if i == j { 0.5 } else { 0.0 };
            assert!((p.covar(0)[(i, j)] - want).abs() < 1e-15);
        }
    }
}

#[test]
fn lqr_holds_x0_under_guessed_dynamics_over_a_long_horizon() {
    // With zero guessed acceleration, x0 is an equilibrium of the guessed dynamics whenever its
    // velocities are zero, and the cost is minimal there: the mean action at x0 is 0.
    let x0 = [0.4, -0.3, 0.0, 0.0, 1.5];
    let p = init_lqr(&InitLqrParams::default(), &x0, 2, 0.05, 30).unwrap();
    for t in 0..30 {
        for i in 0..2 {
            let u: f64 = p.offset(t)[i] + (0..5).map(|j| p.gain(t)[(i, j)] * x0[j]).sum::<f64>();
            assert!(u.abs() < 1e-10, "t = {t}: u[{i}] = {u}");
        }
        // Feedback pulls positions back (negative position gains), except at the last step,
        // where no action affects a later cost and K = 0.
        if t + 1 < 30 {
            assert!(
                p.gain(t)[(0, 0)] < 0.0 && p.gain(t)[(1, 1)] < 0.0,
                "t = {t}"
            );
        } else {
            assert!((0..5).all(|j| p.gain(t)[(0, j)] == 0.0 && p.gain(t)[(1, j)] == 0.0));
        }
    }
}

#[test]
fn explicit_layout_is_equivariant_under_relabelling_the_state() {
    // State (dX = 5) stored as [v1, other, p0, v0, p1] instead of [p0, p1, v0, v1, other].
    let perm = [2usize, 4, 3, 0, 1]; // reference index -> relabelled index
    let x0_ref = [0.3, -0.4, 0.2, 0.1, 0.9];
    let mut x0_perm = [0.0; 5];
    for (r, &q) in perm.iter().enumerate() {
        x0_perm[q] = x0_ref[r];
    }
    let idx = ActuatedIndices {
        positions: vec![perm[0], perm[1]],
        velocities: vec![perm[2], perm[3]],
    };
    let lqr = InitLqrParams {
        init_var: 3.0,
        stiffness: 2.0,
        final_weight: 5.0,
        init_gains: vec![1.0, 2.0],
        init_acc: vec![0.1, -0.2],
        ..InitLqrParams::default()
    };
    let a = init_lqr(&lqr, &x0_ref, 2, 0.05, 8).unwrap();
    let explicit = init_lqr(
        &InitLqrParams {
            indices: Some(ActuatedIndices::contiguous(2)),
            ..lqr.clone()
        },
        &x0_ref,
        2,
        0.05,
        8,
    )
    .unwrap();
    let b = init_lqr(
        &InitLqrParams {
            indices: Some(idx.clone()),
            ..lqr
        },
        &x0_perm,
        2,
        0.05,
        8,
    )
    .unwrap();
    let pd = InitPdParams {
        pos_gains: 3.0,
        vel_gains_mult: 0.2,
        ..InitPdParams::default()
    };
    let c = init_pd(&pd, &x0_ref, 2, 4).unwrap();
    let d = init_pd(
        &InitPdParams {
            indices: Some(idx),
            ..pd
        },
        &x0_perm,
        2,
        4,
    )
    .unwrap();
    for (ref_pol, perm_pol, t_len) in [(&a, &b, 8), (&c, &d, 4)] {
        for t in 0..t_len {
            for i in 0..2 {
                assert!((ref_pol.offset(t)[i] - perm_pol.offset(t)[i]).abs() < 1e-12);
                for (r, &q) in perm.iter().enumerate() {
                    assert!((ref_pol.gain(t)[(i, r)] - perm_pol.gain(t)[(i, q)]).abs() < 1e-12);
                }
                for j in 0..2 {
                    assert!((ref_pol.covar(t)[(i, j)] - perm_pol.covar(t)[(i, j)]).abs() < 1e-12);
                }
            }
        }
    }
    for t in 0..8 {
        assert_eq!(a.gain(t).to_owned(), explicit.gain(t).to_owned());
    }
}

#[test]
fn init_pd_with_fewer_actions_than_joints_gains_the_first_positions_and_their_velocities() {
    // dQ = 3 joints, dU = 2 actions, dX = 2·dQ + 1: positions 0..3, velocities 3..6, one extra.
    let (du, dq) = (2, 3);
    let x0 = [0.1, 0.2, 0.3, -0.1, -0.2, -0.3, 9.0];
    let params = InitPdParams {
        pos_gains: 4.0,
        vel_gains_mult: 0.5,
        init_var: 2.0,
        indices: Some(ActuatedIndices::reference_pd(du, dq)),
    };
    let p = init_pd(&params, &x0, du, 5).unwrap();
    for t in 0..5 {
        let K = p.gain(t);
        for i in 0..du {
            for j in 0..7 {
                let want = if j == i {
                    -4.0
                } else if j == dq + i {
                    -2.0
                } else {
                    0.0
                };
                assert_eq!(K[(i, j)], want, "K[{i},{j}]");
            }
            let want_k = 4.0 * x0[i] + 2.0 * x0[dq + i];
            assert!((p.offset(t)[i] - want_k).abs() < 1e-15);
            assert!((p.chol(t)[(i, i)] - 2.0_f64.sqrt()).abs() < 1e-15);
            assert!((p.precision(t)[(i, i)] - 0.5).abs() < 1e-15);
        }
    }
    // dU ≥ dQ falls back to the contiguous layout, as in the reference.
    assert_eq!(
        ActuatedIndices::reference_pd(2, 2),
        ActuatedIndices::contiguous(2)
    );
}

#[test]
fn initialisers_reject_bad_layouts_and_parameters() {
    let x0 = [0.1, 0.2, 0.3, 0.4];
    let dup = InitPdParams {
        indices: Some(ActuatedIndices {
            positions: vec![0, 1],
            velocities: vec![1, 3],
        }),
        ..InitPdParams::default()
    };
    let e = init_pd(&dup, &x0, 2, 3).unwrap_err();
    let e = input(&e);
    assert!(
        matches!(&e, LinGaussError::Invalid { what, .. } if what == "indices.velocities[0]"),
        "{e}"
    );
    let out = InitLqrParams {
        indices: Some(ActuatedIndices {
            positions: vec![0, 4],
            velocities: vec![2, 3],
        }),
        ..InitLqrParams::default()
    };
    let e = init_lqr(&out, &x0, 2, 0.05, 3).unwrap_err();
    let e = input(&e);
    assert!(
        matches!(&e, LinGaussError::Invalid { what, .. } if what == "indices.positions[1]"),
        "{e}"
    );
    // The contiguous default needs dX ≥ 2 dU.
    let e = init_pd(&InitPdParams::default(), &x0, 3, 3).unwrap_err();
    let e = input(&e);
    assert!(what_of(e).contains("indices.velocities"), "{e}");
    let e = init_lqr(
        &InitLqrParams {
            init_var: 0.0,
            ..InitLqrParams::default()
        },
        &x0,
        2,
        0.05,
        3,
    )
    .unwrap_err();
    let e = input(&e);
    assert!(what_of(e).contains("init_lqr.init_var"), "{e}");
    let e = init_lqr(
        &InitLqrParams {
            init_gains: vec![1.0],
            ..InitLqrParams::default()
        },
        &x0,
        2,
        0.05,
        3,
    )
    .unwrap_err();
    let e = input(&e);
    assert!(what_of(e).contains("init_lqr.init_gains"), "{e}");
    let e = init_pd(&InitPdParams::default(), &[0.0, f64::NAN, 0.0, 0.0], 2, 3).unwrap_err();
    let e = input(&e);
    assert!(
        matches!(&e, LinGaussError::NonFinite { what, .. } if what == "x0[1]"),
        "{e}"
    );
    let e = init_pd(&InitPdParams::default(), &x0, 2, 0).unwrap_err();
    let e = input(&e);
    assert!(what_of(e).starts_with("T:"), "{e}");
}
