//! Hyper-parameter objects read key by key, so that none is ignored: a test takes every
//! hyper-parameter of a golden file into its configuration ([`HyperParams::f64`] and friends) or
//! asserts that the file's value is the one behaviour we implement ([`HyperParams::assert_value`]),
//! and a key it does neither with fails the test when the reader is dropped. A reference output
//! of another variant then fails loudly instead of passing because a field was not looked at.
//!
//! The switches of the reference's PI² and LQR configurations that our implementations have
//! only one way of are asserted here once, for every test that reads such an object
//! ([`expect_pi2_switches`], [`expect_lqr_switches`]).

use std::cell::RefCell;
use std::collections::BTreeSet;

use serde_json::{Map, Value};

use crate::{f64_of, fail, numbers};

/// A golden hyper-parameter object, read key by key. Dropping it (outside a panic) fails the
/// calling test when a key was never read.
#[derive(Debug)]
pub struct HyperParams<'a> {
    what: String,
    map: &'a Map<String, Value>,
    read: RefCell<BTreeSet<&'a str>>,
}

impl<'a> HyperParams<'a> {
    /// A reader of the object `v`, named `what` in messages (e.g. `"<file>: <variant>:
    /// hyperparams"`); panics when `v` is not an object.
    #[track_caller]
    pub fn new(what: impl Into<String>, v: &'a Value) -> Self {
        let what = what.into();
        let map = v
            .as_object()
            .unwrap_or_else(|| fail(format!("{what}: not an object: {v}")));
        Self {
            what,
            map,
            read: RefCell::new(BTreeSet::new()),
        }
    }

    /// The name of this object in messages.
    pub fn what(&self) -> &str {
        &self.what
    }

    /// Whether the object has `key` (does not count as reading it).
    pub fn has(&self, key: &str) -> bool {
        self.map.contains_key(key)
    }

    /// The value of `key`, marked as read (panics when it is missing).
    #[track_caller]
    pub fn value(&self, key: &str) -> &'a Value {
        let (k, v) = self
            .map
            .get_key_value(key)
            .unwrap_or_else(|| fail(format!("{}: no hyper-parameter `{key}`", self.what)));
        self.read.borrow_mut().insert(k.as_str());
        v
    }

    /// A number.
    #[track_caller]
    pub fn f64(&self, key: &str) -> f64 {
        f64_of(self.value(key), &format!("{}.{key}", self.what))
    }

    /// A number or `null` (`None`; e.g. the reference's `covariance_damping: None`).
    #[track_caller]
    pub fn opt_f64(&self, key: &str) -> Option<f64> {
        match self.value(key) {
            Value::Null => None,
            v => Some(f64_of(v, &format!("{}.{key}", self.what))),
        }
    }

    /// A boolean.
    #[track_caller]
    pub fn bool(&self, key: &str) -> bool {
        let v = self.value(key);
        v.as_bool()
            .unwrap_or_else(|| fail(format!("{}.{key}: not a boolean: {v}", self.what)))
    }

    /// A non-negative integer (a count or a size).
    #[track_caller]
    pub fn usize(&self, key: &str) -> usize {
        let v = self.value(key);
        v.as_u64()
            .and_then(|n| usize::try_from(n).ok())
            .unwrap_or_else(|| fail(format!("{}.{key}: not a count: {v}", self.what)))
    }

    /// A string.
    #[track_caller]
    pub fn str(&self, key: &str) -> &'a str {
        let v = self.value(key);
        v.as_str()
            .unwrap_or_else(|| fail(format!("{}.{key}: not a string: {v}", self.what)))
    }

    /// A one-dimensional array of numbers.
    #[track_caller]
    pub fn numbers(&self, key: &str) -> Vec<f64> {
        numbers(self.value(key))
    }

    /// The nested object `key`, as a reader of its own (named `{what}.{key}`), checked when it
    /// is dropped.
    #[track_caller]
    pub fn child(&self, key: &str) -> HyperParams<'a> {
        HyperParams::new(format!("{}.{key}", self.what), self.value(key))
    }

    /// Asserts that `key` holds `ours`, the only value our implementation has, panicking with
    /// `why` otherwise (numbers compare by value: `1` equals `1.0`).
    #[track_caller]
    pub fn assert_value(&self, key: &str, ours: impl Into<Value>, why: &str) {
        let ours = ours.into();
        let v = self.value(key);
        let same = match (v.as_f64(), ours.as_f64()) {
            (Some(a), Some(b)) => a == b,
            _ => *v == ours,
        };
        if !same {
            fail(format!(
                "{}: {key} = {v}, but we implement only {key} = {ours}: {why}",
                self.what
            ));
        }
    }
}

impl Drop for HyperParams<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            return;
        }
        let read = self.read.borrow();
        let left: Vec<&str> = self
            .map
            .keys()
            .map(String::as_str)
            .filter(|k| !read.contains(k))
            .collect();
        if !left.is_empty() {
            fail(format!(
                "{}: hyper-parameter(s) {left:?} not read by the test: feed each into our \
                 configuration, or assert the one value we implement (HyperParams::assert_value)",
                self.what
            ));
        }
    }
}

/// Asserts the keys of a PI² hyper-parameter object (the reference's `TRAJ_OPT_PI2`) that name
/// behaviour our PI² has only one way of: `use_sumexp`, `pi2_use_dgd_eta`, `min_eta`, `max_eta`
/// (the reference's `TrajOptPI2` reads none of them, docs/reference.md §6; ours implements what
/// their defaults name) and `pi2_cons_per_step` (one temperature and one retry increment per
/// step). The test feeds the others (`kl_threshold`, `covariance_damping`, `min_temperature`,
/// `del0`) into its configuration.
#[track_caller]
pub fn expect_pi2_switches(hp: &HyperParams<'_>) {
    hp.assert_value(
        "use_sumexp",
        false,
        "our PI² weights the samples by exp(−(S − min S)/η) normalised by their sum, as the \
         reference's TrajOptPI2 does whatever use_sumexp says",
    );
    hp.assert_value(
        "pi2_use_dgd_eta",
        false,
        "our PI² takes each temperature from the root of the KL dual, or fixed, never from a \
         dual gradient descent (the reference's TrajOptPI2 ignores pi2_use_dgd_eta)",
    );
    hp.assert_value(
        "pi2_cons_per_step",
        true,
        "our PI² keeps one temperature and one retry increment per time step (the reference's \
         false gives one scalar increment, whose per-step indexing crashes)",
    );
    let bounds = "our PI² bounds the temperature only by min_temperature (the reference's \
                  TrajOptPI2 ignores min_eta and max_eta; these are TRAJ_OPT_PI2's defaults)";
    hp.assert_value("min_eta", 1e-8, bounds);
    hp.assert_value("max_eta", 1e16, bounds);
}

/// Asserts the switches of an LQR hyper-parameter object (the reference's `TRAJ_OPT_LQR`) that our
/// LQR-FLM has only one way of: `update_in_bwd_pass` (true: the reference's other path calls a
/// method that does not exist, docs/reference.md §13 row 17) and `cons_per_step`, which must be
/// `per_step`, the constraint of the search the test runs. The test feeds the others (`del0`,
/// `eta_error_threshold`, `min_eta`, `max_eta`, `use_prev_distr`) into its configuration.
#[track_caller]
pub fn expect_lqr_switches(hp: &HyperParams<'_>, per_step: bool) {
    hp.assert_value(
        "update_in_bwd_pass",
        true,
        "our backward pass always builds the new controller as it goes (the reference's false \
         path crashes, docs/reference.md §13 row 17)",
    );
    let why = if per_step {
        "this test runs the per-step search (one KL bound per time step)"
    } else {
        "this test runs the trajectory-level search (one KL bound on the whole trajectory)"
    };
    hp.assert_value("cons_per_step", per_step, why);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tests::json;

    #[test]
    fn every_key_read_passes() {
        let v = json(r#"{"a": 1.5, "b": true, "c": {"d": [1, 2]}, "e": null, "n": 3}"#);
        let hp = HyperParams::new("x", &v);
        assert_eq!(hp.f64("a"), 1.5);
        assert!(hp.bool("b"));
        assert_eq!(hp.child("c").numbers("d"), [1.0, 2.0]);
        assert_eq!(hp.opt_f64("e"), None);
        hp.assert_value("n", 3.0, "integers compare by value");
    }

    #[test]
    #[should_panic(expected = "x: hyper-parameter(s) [\"b\"] not read by the test")]
    fn an_unread_key_fails_on_drop() {
        let v = json(r#"{"a": 1.5, "b": true}"#);
        let hp = HyperParams::new("x", &v);
        hp.f64("a");
    }

    #[test]
    #[should_panic(expected = "x.c: hyper-parameter(s) [\"e\"] not read")]
    fn an_unread_nested_key_fails_on_drop() {
        let v = json(r#"{"c": {"d": 1, "e": 2}}"#);
        let hp = HyperParams::new("x", &v);
        hp.child("c").f64("d");
    }

    #[test]
    #[should_panic(expected = "x: use_sumexp = true, but we implement only use_sumexp = false")]
    fn another_value_of_a_switch_fails() {
        let v = json(r#"{"use_sumexp": true}"#);
        expect_pi2_switches(&HyperParams::new("x", &v));
    }
}
