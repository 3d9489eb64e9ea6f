//! Structured golden values: the variants of a file, decoding golden objects into our types
//! through their serde forms, and comparing our types field by field through the same forms
//! (our policies, dynamics, cost models and search traces serialise with the reference's field
//! names and layouts).

use faer::{Mat, MatRef};
use serde::{de::DeserializeOwned, Serialize};
use serde_json::Value;

use crate::{fail, flat, get, Tol};

/// The fields of a TVLG policy in the reference's JSON form (also `LinGaussPolicy`'s).
pub const POLICY_KEYS: &[&str] = &["K", "k", "pol_covar", "chol_pol_covar", "inv_pol_covar"];

/// The fitted dynamics in a `traj_info` (the fields of `LinGaussDynamics`' JSON form).
pub const DYNAMICS_KEYS: &[&str] = &["Fm", "fv", "dyn_covar", "x0mu", "x0sigma"];

/// The quadratic cost model in a `traj_info` (the fields of `QuadraticCost`'s JSON form).
pub const COST_KEYS: &[&str] = &["cc", "cv", "Cm"];

/// One variant of a golden file with `variants[]`.
#[derive(Clone, Debug)]
pub struct Variant {
    /// `"<file>: <variant name>"`, for messages.
    pub name: String,
    /// `variants[0].inputs`: the full problem, which the later variants share (they list only
    /// the inputs that differ, crates/golden/README.md).
    pub base: Value,
    /// The variant itself (`name`, `hyperparams`, its own `inputs`, `outputs`, …).
    pub value: Value,
}

/// Every variant of every file of the golden case `case` ([`crate::cases`]), in file order.
pub fn variants(case: &str) -> Vec<Variant> {
    let mut out = Vec::new();
    for (path, v) in crate::cases(case) {
        let vars = get(&v, "variants")
            .as_array()
            .unwrap_or_else(|| fail(format!("{}: `variants` is not a list", path.display())));
        let base = get(vars.first().unwrap_or(&Value::Null), "inputs").clone();
        for var in vars {
            let name = get(var, "name")
                .as_str()
                .unwrap_or_else(|| fail(format!("{}: variant without a name", path.display())));
            out.push(Variant {
                name: format!("{}: {name}", path.display()),
                base: base.clone(),
                value: var.clone(),
            });
        }
    }
    out
}

/// The object of `v`'s entries `keys`, e.g. `pick(traj_info, DYNAMICS_KEYS)`: the fitted
/// dynamics of a `traj_info`, which also holds the cost model (panics on a missing key).
pub fn pick(v: &Value, keys: &[&str]) -> Value {
    Value::Object(
        keys.iter()
            .map(|k| ((*k).to_owned(), get(v, k).clone()))
            .collect(),
    )
}

/// Decodes the golden value `v` into `T` through its serde form (a policy, samples, the
/// dynamics [`pick`]ed from a `traj_info`, …), panicking with `what` and the decoder's message.
#[track_caller]
pub fn parse<T: DeserializeOwned>(v: &Value, what: &str) -> T {
    T::deserialize(v).unwrap_or_else(|e| fail(format!("golden `{what}`: {e}")))
}

/// The fitted dynamics ([`DYNAMICS_KEYS`]) and the quadratic cost model ([`COST_KEYS`]) of a
/// golden `traj_info`, decoded into our types (`LinGaussDynamics`, `QuadraticCost`).
#[track_caller]
pub fn traj_info<D: DeserializeOwned, C: DeserializeOwned>(ti: &Value) -> (D, C) {
    (
        parse(&pick(ti, DYNAMICS_KEYS), "traj_info (dynamics)"),
        parse(&pick(ti, COST_KEYS), "traj_info (cost model)"),
    )
}

/// A two-dimensional golden array `[rows][cols]` (e.g. the costs `cs[N][T]`) as a matrix
/// (panics on any other shape).
pub fn mat(v: &Value) -> Mat<f64> {
    let (x, shape) = flat(v);
    match shape[..] {
        [r, c] if x.len() == r * c => Mat::from_fn(r, c, |i, j| x[i * c + j]),
        _ => fail(format!(
            "golden: expected a rectangular two-dimensional array, found shape {shape:?} \
             with {} numbers",
            x.len()
        )),
    }
}

/// A matrix's entries in C (row-major) order, the golden arrays' order.
pub fn flat_mat(m: MatRef<'_, f64>) -> Vec<f64> {
    (0..m.nrows())
        .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
        .collect()
}

/// `v` flattened in C order with its shape, as [`flat`], except that `null` (what serde_json
/// writes for a NaN or an infinity) reads as NaN, so that a comparison reports it.
fn flat_lossy(what: &str, v: &Value) -> (Vec<f64>, Vec<usize>) {
    fn rec(what: &str, v: &Value, depth: usize, shape: &mut Vec<usize>, out: &mut Vec<f64>) {
        match v {
            Value::Array(a) => {
                if shape.len() == depth {
                    shape.push(a.len());
                }
                for x in a {
                    rec(what, x, depth + 1, shape, out);
                }
            }
            Value::Number(n) => out.push(n.as_f64().unwrap_or(f64::NAN)),
            Value::Null => out.push(f64::NAN),
            other => fail(format!("{what}: expected numbers, found {other}")),
        }
    }
    let (mut shape, mut out) = (Vec::new(), Vec::new());
    rec(what, v, 0, &mut shape, &mut out);
    (out, shape)
}

/// Asserts the fields `keys` of `actual`'s JSON form (its serde form: our policies, dynamics,
/// cost models and trace entries use the reference's field names and layouts, e.g.
/// [`POLICY_KEYS`]) against the same fields of the golden object `expected` at `tol`, each
/// reported as `{what}.{key}`. The shapes must agree too.
#[track_caller]
pub fn assert_fields<T: Serialize + ?Sized>(
    what: &str,
    actual: &T,
    expected: &Value,
    keys: &[&str],
    tol: Tol,
) {
    let json = serde_json::to_value(actual)
        .unwrap_or_else(|e| fail(format!("{what}: serialising our value: {e}")));
    for key in keys {
        let w = format!("{what}.{key}");
        let ours = json
            .get(key)
            .unwrap_or_else(|| fail(format!("{w}: our JSON form has no such field")));
        let (a, a_shape) = flat_lossy(&w, ours);
        let e = get(expected, key);
        let (_, e_shape) = flat(e);
        assert_eq!(a_shape, e_shape, "{w}: our shape, the golden one");
        tol.check(&w, &a, e);
    }
}

/// Asserts a dual search's trace, one entry per backward pass whose JSON form has the fields
/// `eta_in`, `eta_after_pd_fix`, `kl` (kl-lqr's `TraceEntry`), against a golden `dgd_trace` /
/// `lqr_dgd_trace` list: the same number of passes, both η at `rel` without an absolute floor
/// (η spans decades), the KL at `rel` with the floor `kl_abs`.
#[track_caller]
pub fn assert_trace<T: Serialize>(
    what: &str,
    trace: &[T],
    expected: &Value,
    rel: f64,
    kl_abs: f64,
) {
    let theirs = expected
        .as_array()
        .unwrap_or_else(|| fail(format!("{what}: the golden trace is not a list")));
    assert_eq!(
        trace.len(),
        theirs.len(),
        "{what}: backward passes, ours and the reference's"
    );
    for (i, (ours, theirs)) in trace.iter().zip(theirs).enumerate() {
        let w = format!("{what}[{i}]");
        let eta = Tol::Plain { rel, abs: 0.0 };
        assert_fields(&w, ours, theirs, &["eta_in", "eta_after_pd_fix"], eta);
        let kl = Tol::Plain { rel, abs: kl_abs };
        assert_fields(&w, ours, theirs, &["kl"], kl);
    }
}

/// Asserts that a problem's golden `dims` object (`dX`, `dU`, `T`, `N`) states exactly the sizes
/// the test took from the arrays: `[dx, du, t_len, n]` (the horizon `t_len`, `n` samples).
#[track_caller]
pub fn assert_dims(what: &str, dims: &Value, [dx, du, t_len, n]: [usize; 4]) {
    let obj = dims
        .as_object()
        .unwrap_or_else(|| fail(format!("{what}: `dims` is not an object: {dims}")));
    let expected = [("dX", dx), ("dU", du), ("T", t_len), ("N", n)];
    let mut keys: Vec<&str> = obj.keys().map(String::as_str).collect();
    keys.sort_unstable();
    assert_eq!(
        keys,
        ["N", "T", "dU", "dX"],
        "{what}: the sizes `dims` names"
    );
    for (key, size) in expected {
        assert_eq!(
            obj[key].as_u64(),
            Some(size as u64),
            "{what}: dims.{key} = {}, the arrays have {size}",
            obj[key]
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tests::json;

    const EXACT: Tol = Tol::Plain {
        rel: 1e-9,
        abs: 0.0,
    };

    #[test]
    fn pick_mat_and_flat_mat_round_trip() {
        let v = json(r#"{"a": [[1, 2, 3], [4, 5, 6]], "b": 7, "c": 8}"#);
        assert_eq!(
            pick(&v, &["a", "b"]),
            json(r#"{"a": [[1, 2, 3], [4, 5, 6]], "b": 7}"#)
        );
        let m = mat(get(&v, "a"));
        assert_eq!((m.nrows(), m.ncols()), (2, 3));
        assert_eq!(flat_mat(m.as_ref()), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    }

    #[test]
    #[should_panic(expected = "rectangular")]
    fn mat_rejects_a_ragged_array() {
        mat(&json("[[1, 2], [3]]"));
    }

    #[test]
    #[should_panic(expected = "x.k: worst element [1]")]
    fn assert_fields_reports_the_field() {
        let ours = json(r#"{"k": [1.0, 2.5], "K": [[1.0]]}"#);
        let golden = json(r#"{"k": [1.0, 2.0], "K": [[1.0]]}"#);
        assert_fields("x", &ours, &golden, &["K"], EXACT);
        assert_fields("x", &ours, &golden, &["k"], EXACT);
    }

    #[test]
    #[should_panic(expected = "x.k: our shape")]
    fn assert_fields_compares_shapes() {
        let ours = json(r#"{"k": [[1.0, 2.0]]}"#);
        assert_fields("x", &ours, &json(r#"{"k": [[1.0], [2.0]]}"#), &["k"], EXACT);
    }

    #[test]
    #[should_panic(expected = "got NaN")]
    fn a_nan_of_ours_fails_the_comparison() {
        let ours = std::collections::BTreeMap::from([("v", vec![(f64::NAN, 1.0)])]);
        assert_fields("x", &ours, &json(r#"{"v": [[1.0, 1.0]]}"#), &["v"], EXACT);
    }

    #[test]
    #[should_panic(expected = "dims.T = 10, the arrays have 12")]
    fn assert_dims_compares_every_size() {
        let d = json(r#"{"dX": 4, "dU": 2, "T": 10, "N": 5}"#);
        assert_dims("x", &d, [4, 2, 10, 5]);
        assert_dims("x", &d, [4, 2, 12, 5]);
    }
}
