//! Helpers shared by the tests: golden arrays → faer, and central differences.

use faer::Mat;
use golden::Value;

/// A `[rows][cols]` golden array as a matrix.
pub fn mat2(v: &Value) -> Mat<f64> {
    let (f, s) = golden::flat(v);
    assert_eq!(s.len(), 2, "expected a 2-d array, shape {s:?}");
    Mat::from_fn(s[0], s[1], |i, j| f[i * s[1] + j])
}

/// A `[T][rows][cols]` golden array as `T` matrices.
pub fn mats3(v: &Value) -> Vec<Mat<f64>> {
    let (f, s) = golden::flat(v);
    assert_eq!(s.len(), 3, "expected a 3-d array, shape {s:?}");
    (0..s[0])
        .map(|t| Mat::from_fn(s[1], s[2], |i, j| f[(t * s[1] + i) * s[2] + j]))
        .collect()
}

/// A `[T][D][rows][cols]` golden array as `T` lists of `D` matrices.
pub fn mats4(v: &Value) -> Vec<Vec<Mat<f64>>> {
    let (f, s) = golden::flat(v);
    assert_eq!(s.len(), 4, "expected a 4-d array, shape {s:?}");
    (0..s[0])
        .map(|t| {
            (0..s[1])
                .map(|k| Mat::from_fn(s[2], s[3], |i, j| f[((t * s[1] + k) * s[2] + i) * s[3] + j]))
                .collect()
        })
        .collect()
}

/// Row-major flattening of a matrix (C order, as the golden files store it).
pub fn flat_mat(m: faer::MatRef<'_, f64>) -> Vec<f64> {
    let mut out = Vec::with_capacity(m.nrows() * m.ncols());
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            out.push(m[(i, j)]);
        }
    }
    out
}

/// The entries of a column.
pub fn flat_col(c: faer::ColRef<'_, f64>) -> Vec<f64> {
    (0..c.nrows()).map(|i| c[i]).collect()
}

/// Asserts `|a − e| ≤ tol · max(1, max|e|)` elementwise, reporting the worst entry.
#[track_caller]
pub fn assert_fd(what: &str, analytic: &[f64], numeric: &[f64], tol: f64) {
    assert_eq!(analytic.len(), numeric.len(), "{what}: lengths");
    let scale = numeric.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
    let (mut worst, mut at) = (0.0_f64, 0);
    for (i, (a, n)) in analytic.iter().zip(numeric).enumerate() {
        let e = (a - n).abs();
        if e > worst || e.is_nan() {
            (worst, at) = (e, i);
        }
    }
    assert!(
        worst <= tol * scale,
        "{what}: analytic vs finite difference differ by {worst:e} at flat {at} \
         (analytic {}, numeric {}, scale {scale:e})",
        analytic[at],
        numeric[at]
    );
}

/// `golden::assert_close` that also prints the worst ratio |a − e| / (abs + rel·|e|).
#[track_caller]
pub fn close(what: &str, actual: &[f64], expected: &golden::Value, rel: f64, abs: f64) {
    let (e, _) = golden::flat(expected);
    if let Some((i, _, _, r)) = golden::worst(actual, &e, rel, abs) {
        eprintln!("{what}: worst ratio {r:.3e} at flat {i}");
    }
    golden::assert_close(what, actual, expected, rel, abs);
}
