//! `costs.json`: both loss shapes' `l`, `lx`, `lxx` for three `(l1, l2, alpha)` settings,
//! and the four ramps, at the golden tolerance (rel 1e-6, abs 1e-9). The log shape is
//! compared in `LogHessian::Reference` mode; the exact mode is shown to differ from it and
//! to agree with finite differences.

use cost::{evall1l2term, evallogl2term, ramp_multiplier, LogHessian, Loss, LossWorkspace, Ramp};
use faer::{Col, Mat};
use golden::{get, Value};

use crate::common::{assert_fd, close, flat_mat, mat2, mats3, mats4};

const REL: f64 = 1e-6;
const ABS: f64 = 1e-9;

struct Inputs {
    wp: Mat<f64>,
    d: Mat<f64>,
    jd: Vec<Mat<f64>>,
    jdd: Vec<Vec<Mat<f64>>>,
}

fn inputs(v: &Value) -> Inputs {
    Inputs {
        wp: mat2(get(v, "inputs/wp")),
        d: mat2(get(v, "inputs/d")),
        jd: mats3(get(v, "inputs/Jd")),
        jdd: mats4(get(v, "inputs/Jdd")),
    }
}

fn flat_lxx(lxx: &[Mat<f64>]) -> Vec<f64> {
    lxx.iter().flat_map(|m| flat_mat(m.as_ref())).collect()
}

fn settings(v: &Value) -> Vec<(String, f64, f64, f64, &Value)> {
    let terms = get(v, "outputs/terms")
        .as_object()
        .expect("outputs/terms is an object");
    terms
        .iter()
        .map(|(name, s)| {
            let num = |k: &str| golden::f64_of(get(s, k), k);
            (name.clone(), num("l1"), num("l2"), num("alpha"), s)
        })
        .collect()
}

#[test]
fn loss_shapes_match_golden() {
    let files = golden::cases("costs");
    for (path, v) in &files {
        let inp = inputs(v);
        let cases = settings(v);
        assert!(!cases.is_empty(), "{}: no loss settings", path.display());
        for (name, l1, l2, alpha, s) in cases {
            let r = evall1l2term(
                inp.wp.as_ref(),
                inp.d.as_ref(),
                &inp.jd,
                Some(&inp.jdd),
                l1,
                l2,
                alpha,
            )
            .unwrap();
            let e = get(s, "evall1l2term");
            close(&format!("{name} sqrt l"), &r.l, get(e, "l"), REL, ABS);
            close(
                &format!("{name} sqrt lx"),
                &flat_mat(r.lx.as_ref()),
                get(e, "lx"),
                REL,
                ABS,
            );
            close(
                &format!("{name} sqrt lxx"),
                &flat_lxx(&r.lxx),
                get(e, "lxx"),
                REL,
                ABS,
            );

            let r = evallogl2term(
                inp.wp.as_ref(),
                inp.d.as_ref(),
                &inp.jd,
                Some(&inp.jdd),
                l1,
                l2,
                alpha,
                LogHessian::Reference,
            )
            .unwrap();
            let e = get(s, "evallogl2term");
            close(&format!("{name} log l"), &r.l, get(e, "l"), REL, ABS);
            close(
                &format!("{name} log lx"),
                &flat_mat(r.lx.as_ref()),
                get(e, "lx"),
                REL,
                ABS,
            );
            close(
                &format!("{name} log lxx (reference)"),
                &flat_lxx(&r.lxx),
                get(e, "lxx"),
                REL,
                ABS,
            );
        }
    }
}

/// Value and state derivatives of the loss on the quadratic residual model
/// `d(x) = d0 + Jd x + ½ [xᵀ Jdd_i x]_i`, whose Jacobian at `x = 0` is `Jd` and whose second
/// derivatives are `sym(Jdd_i)`: so at `x = 0` it reproduces the golden inputs exactly.
fn model(loss: &Loss, inp: &Inputs, t: usize, x: &[f64]) -> (f64, Vec<f64>, Mat<f64>) {
    let (dd, dx) = (inp.d.ncols(), x.len());
    let wp: Vec<f64> = (0..dd).map(|i| inp.wp[(t, i)]).collect();
    let h = &inp.jdd[t];
    let d: Vec<f64> = (0..dd)
        .map(|i| {
            let mut v = inp.d[(t, i)];
            for a in 0..dx {
                v += inp.jd[t][(i, a)] * x[a];
                for b in 0..dx {
                    v += 0.5 * x[a] * h[i][(a, b)] * x[b];
                }
            }
            v
        })
        .collect();
    let jd = Mat::from_fn(dd, dx, |i, b| {
        inp.jd[t][(i, b)]
            + 0.5
                * (0..dx)
                    .map(|a| x[a] * (h[i][(a, b)] + h[i][(b, a)]))
                    .sum::<f64>()
    });
    let mut lx = Col::zeros(dx);
    let mut lxx = Mat::zeros(dx, dx);
    let mut ws = LossWorkspace::new(dd, dx);
    let l = loss
        .eval_step(
            &wp,
            &d,
            jd.as_ref(),
            Some(h),
            lx.as_mut(),
            lxx.as_mut(),
            &mut ws,
        )
        .unwrap();
    ((l), (0..dx).map(|a| lx[a]).collect(), lxx)
}

#[test]
fn exact_log_hessian_differs_from_reference_and_matches_finite_differences() {
    for (_, v) in &golden::cases("costs") {
        let inp = inputs(v);
        let dx = inp.jd[0].ncols();
        for (name, l1, l2, alpha, s) in settings(v) {
            let exact = evallogl2term(
                inp.wp.as_ref(),
                inp.d.as_ref(),
                &inp.jd,
                Some(&inp.jdd),
                l1,
                l2,
                alpha,
                LogHessian::Exact,
            )
            .unwrap();
            let (golden_lxx, _) = golden::flat(get(s, "evallogl2term/lxx"));
            let ours = flat_lxx(&exact.lxx);
            let scale = golden_lxx.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            let diff = ours
                .iter()
                .zip(&golden_lxx)
                .fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
            // (The two Hessians differ only through the log term, present when l1 > 0.)
            assert!(
                l1 == 0.0 || diff > 1e-3 * scale,
                "{name}: exact log Hessian should differ from the reference's (diff {diff:e}, scale {scale:e})"
            );
            // the gradient is the same in both modes
            close(
                &format!("{name} exact log lx"),
                &flat_mat(exact.lx.as_ref()),
                get(s, "evallogl2term/lx"),
                REL,
                ABS,
            );

            for shape_loss in [
                Loss::logl2(l1, l2, alpha, LogHessian::Exact),
                Loss::l1l2(l1, l2, alpha),
            ] {
                for t in 0..inp.d.nrows() {
                    let x0 = vec![0.0; dx];
                    let (_, g0, h0) = model(&shape_loss, &inp, t, &x0);
                    let hstep = 1e-5;
                    let mut g_fd = vec![0.0; dx];
                    let mut h_fd = Mat::<f64>::zeros(dx, dx);
                    for a in 0..dx {
                        let (mut xp, mut xm) = (x0.clone(), x0.clone());
                        xp[a] += hstep;
                        xm[a] -= hstep;
                        let (lp, gp, _) = model(&shape_loss, &inp, t, &xp);
                        let (lm, gm, _) = model(&shape_loss, &inp, t, &xm);
                        g_fd[a] = (lp - lm) / (2.0 * hstep);
                        for b in 0..dx {
                            h_fd[(b, a)] = (gp[b] - gm[b]) / (2.0 * hstep);
                        }
                    }
                    let what = format!("{name} {:?} t={t}", shape_loss.shape);
                    assert_fd(&format!("{what} lx"), &g0, &g_fd, 1e-6);
                    assert_fd(
                        &format!("{what} lxx"),
                        &flat_mat(h0.as_ref()),
                        &flat_mat(h_fd.as_ref()),
                        1e-6,
                    );
                    if shape_loss.shape == cost::LossShape::LogL2 {
                        // and the stored (reference) Hessian does not pass the same check
                        let (gl, _) = golden::flat(get(s, "evallogl2term/lxx"));
                        let stored = &gl[t * dx * dx..(t + 1) * dx * dx];
                        let fd = flat_mat(h_fd.as_ref());
                        let err = stored
                            .iter()
                            .zip(&fd)
                            .fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
                        let sc = fd.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
                        assert!(
                            l1 == 0.0 || err > 1e-4 * sc,
                            "{what}: reference Hessian unexpectedly exact"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn ramps_match_golden() {
    for (_, v) in &golden::cases("costs") {
        let ramps = get(v, "outputs/ramps").as_object().expect("ramps object");
        assert!(!ramps.is_empty(), "no ramps");
        for (name, r) in ramps {
            let ramp: Ramp = serde_json::from_value(Value::String(name.clone())).unwrap();
            let t_len = get(r, "T").as_u64().unwrap() as usize;
            let mult = golden::f64_of(get(r, "wp_final_multiplier"), "wp_final_multiplier");
            let ours = ramp_multiplier(ramp, t_len, mult).unwrap();
            close(name, &ours, get(r, "value"), REL, ABS);
            for (t, &o) in ours.iter().enumerate() {
                assert_eq!(o, ramp.value(t, t_len, mult));
            }
        }
    }
}
