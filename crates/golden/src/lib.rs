//! # golden — conformance-test support
//!
//! The golden vectors produced by the reference implementation (cbfinn/gps @ 82fa6cc) live,
//! unchanged, in this crate's `data/` folder ([`DATA_DIR`]), at two problem sizes (`*_small`,
//! `*_medium`). Conformance tests ask for every file of one **case** ([`cases`]: `dyn_lr`,
//! `dyn_gmm`, `fwd_kl`, …, the value of each file's `case` field, which its name starts with) in
//! the folder named by the environment variable `PILQR_GOLDEN_DIR` (default: [`DATA_DIR`]), so
//! the suite can be pointed at any other reference output of the same format, at any size:
//!
//! * the files found for a case are reported on stderr (run with `--nocapture` to see them);
//! * a case with no file is an error in the crate's own folder (its completeness is also
//!   checked directly by [`CASES`]' test) and, in any other folder, reported and skipped;
//! * a folder with no golden file at all (no `*.json`) is an error, so a wrong path cannot
//!   silently skip the whole suite.
//!
//! Comparisons ([`assert_close`] and friends) are elementwise `|a − e| ≤ abs + rel·|e|` and
//! report the worst element with its index path; [`assert_close_scaled`] puts the absolute floor
//! at a fraction of the array's largest entry.
//!
//! Structured values go through their serde forms, which use the reference's field names and
//! layouts: [`variants`] of a file, [`parse`] (a golden object into one of our types, e.g. the
//! dynamics [`pick`]ed from a `traj_info`), [`assert_fields`] (our value's fields, e.g.
//! [`POLICY_KEYS`], against a golden object's), [`assert_trace`] (a dual search's passes).
//! Hyper-parameter objects are read through [`HyperParams`], which fails the test on a key it
//! neither fed into the configuration nor asserted. The files themselves are described in the
//! crate's `README.md`.
//!
//! ## Example
//!
//! The reference's linear ramp `(t+1)/T`, with the last step times `wp_final_multiplier`, against
//! its golden values (computed in float32 by the reference, hence the 1e-6 tolerance):
//!
//! ```rust
//! use golden::{assert_close, cases, f64_of, get};
//!
//! for (_path, file) in cases("costs") {
//!     let ramp = get(&file, "outputs/ramps/RAMP_LINEAR");
//!     let t_len = f64_of(get(ramp, "T"), "T") as usize;
//!     let last = f64_of(get(ramp, "wp_final_multiplier"), "wp_final_multiplier");
//!     let mut ours: Vec<f64> = (0..t_len).map(|t| (t + 1) as f64 / t_len as f64).collect();
//!     ours[t_len - 1] *= last;
//!     assert_close("RAMP_LINEAR", &ours, get(ramp, "value"), 1e-6, 1e-9);
//! }
//! ```

#![forbid(unsafe_code)]

mod fields;
mod hyper;

use std::path::{Path, PathBuf};

pub use fields::{
    assert_dims, assert_fields, assert_trace, flat_mat, mat, parse, pick, traj_info, variants,
    Variant, COST_KEYS, DYNAMICS_KEYS, POLICY_KEYS,
};
pub use hyper::{expect_lqr_switches, expect_pi2_switches, HyperParams};
pub use serde_json::Value;

/// Environment variable naming the folder of golden files.
pub const GOLDEN_DIR_VAR: &str = "PILQR_GOLDEN_DIR";

/// This crate's own folder of golden files.
pub const DATA_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data");

/// Every case the suite tests, with the sizes of it that [`DATA_DIR`] holds (`None`: one file
/// without a size, named after the case).
pub const CASES: &[(&str, &[&str])] = &[
    ("costs", &[]),
    ("lin_gauss_init", &[]),
    ("dyn_lr", &["small", "medium"]),
    ("dyn_gmm", &["small", "medium"]),
    ("fwd_kl", &["small", "medium"]),
    ("lqr_traj", &["small", "medium"]),
    ("lqr_step", &["small", "medium"]),
    ("pi2", &["small", "medium"]),
    ("pilqr", &["small", "medium"]),
    ("pilqr_stepadjust", &["small", "medium"]),
    ("pilqr_two_iter", &["small", "medium"]),
    ("mdgps", &["small"]),
];

/// The folder of golden files: `$PILQR_GOLDEN_DIR`, or [`DATA_DIR`].
pub fn dir() -> PathBuf {
    match std::env::var_os(GOLDEN_DIR_VAR) {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => PathBuf::from(DATA_DIR),
    }
}

/// Fails the calling test with `msg`: this crate is test support, so a missing or malformed golden
/// file ends the test that asked for it.
#[track_caller]
fn fail(msg: String) -> ! {
    panic!("{msg}") // ok: test support; a bad golden file fails the test
}

/// Every file of the golden case `case` in [`dir`] (name starting with `case`, `"case"` field
/// equal to it), sorted by name, parsed.
///
/// Panics (this is test support) when the folder has no JSON file at all, a file does not
/// parse, or the case has no file in [`DATA_DIR`]; in another folder, a case without a file is
/// reported on stderr and gives an empty list.
pub fn cases(case: &str) -> Vec<(PathBuf, Value)> {
    let d = dir();
    let found = cases_in(&d, case);
    let names: Vec<String> = found
        .iter()
        .filter_map(|(p, _)| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect();
    if found.is_empty() {
        if same_folder(&d, Path::new(DATA_DIR)) {
            fail(format!(
                "golden: no file of case `{case}` in the crate's own folder {}",
                d.display()
            ));
        }
        eprintln!(
            "golden: no file of case `{case}` in {}; skipped",
            d.display()
        );
    } else {
        eprintln!(
            "golden: case `{case}`: {} file(s) in {}: {}",
            found.len(),
            d.display(),
            names.join(", ")
        );
    }
    found
}

fn same_folder(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
}

/// [`cases`] in the folder `d`, without reporting.
fn cases_in(d: &Path, case: &str) -> Vec<(PathBuf, Value)> {
    let entries = std::fs::read_dir(d).unwrap_or_else(|e| {
        fail(format!(
            "golden folder {} ({GOLDEN_DIR_VAR}): {e}",
            d.display()
        ))
    });
    let mut all: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    assert!(
        !all.is_empty(),
        "golden folder {} ({GOLDEN_DIR_VAR}) holds no golden file (*.json)",
        d.display()
    );
    all.sort();
    all.into_iter()
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with(case))
        })
        .map(|p| {
            let text = std::fs::read_to_string(&p)
                .unwrap_or_else(|e| fail(format!("reading {}: {e}", p.display())));
            let v: Value = serde_json::from_str(&text)
                .unwrap_or_else(|e| fail(format!("parsing {}: {e}", p.display())));
            (p, v)
        })
        .filter(|(_, v)| v.get("case").and_then(Value::as_str) == Some(case))
        .collect()
}

/// Follows a `/`-separated path of object keys and array indices, panicking with the path
/// when a step is missing.
pub fn get<'a>(v: &'a Value, path: &str) -> &'a Value {
    let mut cur = v;
    for key in path.split('/').filter(|k| !k.is_empty()) {
        cur = match cur {
            Value::Array(a) => key
                .parse::<usize>()
                .ok()
                .and_then(|i| a.get(i))
                .unwrap_or_else(|| fail(format!("golden path `{path}`: no index `{key}`"))),
            _ => cur
                .get(key)
                .unwrap_or_else(|| fail(format!("golden path `{path}`: no key `{key}`"))),
        };
    }
    cur
}

/// A number (panics with `what` if not a number).
pub fn f64_of(v: &Value, what: &str) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| fail(format!("golden `{what}`: not a number: {v}")))
}

/// A one-dimensional array of numbers (panics on anything else).
pub fn numbers(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| fail(format!("golden: expected an array of numbers, found {v}")))
        .iter()
        .map(|x| f64_of(x, "array entry"))
        .collect()
}

/// A per-step quantity of horizon `t_len`: an array of that length, or a scalar the reference
/// broadcasts over the horizon (panics on anything else).
pub fn per_step(v: &Value, t_len: usize) -> Vec<f64> {
    match v {
        Value::Array(_) => {
            let out = numbers(v);
            assert_eq!(
                out.len(),
                t_len,
                "golden per-step array of length {}, horizon {t_len}",
                out.len()
            );
            out
        }
        s => vec![f64_of(s, "per-step scalar"); t_len],
    }
}

/// Flattens a nested numeric array (any depth, C order) with its shape.
pub fn flat(v: &Value) -> (Vec<f64>, Vec<usize>) {
    fn rec(v: &Value, depth: usize, shape: &mut Vec<usize>, out: &mut Vec<f64>) {
        match v {
            Value::Array(a) => {
                if shape.len() == depth {
                    shape.push(a.len());
                }
                for x in a {
                    rec(x, depth + 1, shape, out);
                }
            }
            Value::Number(n) => out.push(n.as_f64().unwrap_or(f64::NAN)),
            other => fail(format!(
                "golden: expected a number or an array, found {other}"
            )),
        }
    }
    let (mut shape, mut out) = (Vec::new(), Vec::new());
    rec(v, 0, &mut shape, &mut out);
    (out, shape)
}

fn index_path(mut i: usize, shape: &[usize]) -> String {
    let mut idx = vec![0; shape.len()];
    for d in (0..shape.len()).rev() {
        let s = shape[d].max(1);
        idx[d] = i % s;
        i /= s;
    }
    format!("{idx:?}")
}

/// Worst elementwise violation of `|a − e| ≤ abs + rel·|e|`, as (index, actual, expected, ratio),
/// where `ratio = |a − e| / (abs + rel·|e|)`; `None` when the lengths differ.
pub fn worst(
    actual: &[f64],
    expected: &[f64],
    rel: f64,
    abs: f64,
) -> Option<(usize, f64, f64, f64)> {
    if actual.len() != expected.len() {
        return None;
    }
    let mut w = (0, 0.0, 0.0, 0.0_f64);
    for (i, (&a, &e)) in actual.iter().zip(expected).enumerate() {
        let r = if a.is_nan() || e.is_nan() {
            f64::INFINITY
        } else {
            (a - e).abs() / (abs + rel * e.abs())
        };
        if r > w.3 || i == 0 {
            w = (i, a, e, r);
        }
    }
    Some(w)
}

/// Asserts `actual` (flattened in C order) matches the golden array `expected` elementwise
/// within `abs + rel·|e|`, reporting the worst element and its index.
#[track_caller]
pub fn assert_close(what: &str, actual: &[f64], expected: &Value, rel: f64, abs: f64) {
    let (e, shape) = flat(expected);
    assert_close_flat(what, actual, &e, &shape, rel, abs);
}

/// As [`assert_close`] with an already flattened expectation and its shape.
#[track_caller]
pub fn assert_close_flat(
    what: &str,
    actual: &[f64],
    expected: &[f64],
    shape: &[usize],
    rel: f64,
    abs: f64,
) {
    assert_eq!(
        actual.len(),
        expected.len(),
        "{what}: {} values computed, golden has {} (shape {shape:?})",
        actual.len(),
        expected.len()
    );
    if let Some((i, a, e, r)) = worst(actual, expected, rel, abs) {
        assert!(
            r <= 1.0,
            "{what}: worst element {} (flat {i}): got {a:e}, golden {e:e}, |diff| = {:e} > {abs:e} + {rel:e}·|golden|",
            index_path(i, shape),
            (a - e).abs()
        );
    }
}

/// As [`assert_close`] with the absolute floor at `max(abs, rel·max|e|)`: relative agreement
/// where the array is at its scale, absolute where its entries cancel far below it (a dual
/// temperature accurate to `rel` moves every entry by about `rel` of the array's scale).
#[track_caller]
pub fn assert_close_scaled(what: &str, actual: &[f64], expected: &Value, rel: f64, abs: f64) {
    let (e, shape) = flat(expected);
    let scale = e.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    assert_close_flat(what, actual, &e, &shape, rel, abs.max(rel * scale));
}

/// A tolerance: [`assert_close`]'s or [`assert_close_scaled`]'s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Tol {
    /// `|a − e| ≤ abs + rel·|e|` elementwise: closed-form results.
    Plain {
        /// Relative part.
        rel: f64,
        /// Absolute floor.
        abs: f64,
    },
    /// The same with the floor at `max(abs, rel·max|e|)`: results downstream of a dual
    /// temperature, accurate to `rel` of their array's scale.
    Scaled {
        /// Relative part, also the floor's fraction of the largest entry.
        rel: f64,
        /// Smallest absolute floor.
        abs: f64,
    },
}

impl Tol {
    /// Asserts `actual` against the golden array `expected` at this tolerance.
    #[track_caller]
    pub fn check(self, what: &str, actual: &[f64], expected: &Value) {
        match self {
            Tol::Plain { rel, abs } => assert_close(what, actual, expected, rel, abs),
            Tol::Scaled { rel, abs } => assert_close_scaled(what, actual, expected, rel, abs),
        }
    }
}

/// Asserts a scalar within `abs + rel·|e|`.
#[track_caller]
pub fn assert_close_scalar(what: &str, actual: f64, expected: f64, rel: f64, abs: f64) {
    assert_close_flat(what, &[actual], &[expected], &[1], rel, abs);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `s` parsed.
    pub(crate) fn json(s: &str) -> Value {
        serde_json::from_str(s).unwrap() // ok: unit test
    }

    /// The crate's own folder holds every case at every size [`CASES`] lists, and nothing else.
    #[test]
    fn crate_folder_holds_every_case_at_every_size() {
        let d = Path::new(DATA_DIR);
        let mut expected = 0;
        for (case, sizes) in CASES {
            let found = cases_in(d, case);
            let got: Vec<&str> = found
                .iter()
                .map(|(_, v)| v.get("size").and_then(Value::as_str).unwrap_or(""))
                .collect();
            if sizes.is_empty() {
                assert_eq!(got, [""], "case {case}: one file without a size");
            }
            for size in *sizes {
                assert!(got.contains(size), "case {case}: no `{size}` file");
            }
            assert!(
                got.iter().all(|s| s.is_empty() || sizes.contains(s)),
                "case {case}: sizes {got:?}"
            );
            expected += found.len();
        }
        let json = std::fs::read_dir(d)
            .unwrap() // ok: unit test
            .filter(|e| {
                e.as_ref()
                    .is_ok_and(|e| e.path().extension().is_some_and(|x| x == "json"))
            })
            .count();
        assert_eq!(json, expected, "files in {DATA_DIR} that belong to no case");
    }

    #[test]
    fn worst_reports_index_and_ratio() {
        let (i, _, _, r) = worst(&[1.0, 2.0, 3.5], &[1.0, 2.0, 3.0], 0.1, 0.0).unwrap(); // ok: unit test
        assert_eq!(i, 2);
        assert!((r - 0.5 / 0.3).abs() < 1e-12);
        assert_eq!(index_path(5, &[2, 3]), "[1, 2]");
    }

    #[test]
    #[should_panic(expected = "worst element [1]")]
    fn assert_close_fails_outside_tolerance() {
        assert_close("x", &[1.0, 2.1], &json("[1.0, 2.0]"), 1e-6, 1e-9);
    }
}
