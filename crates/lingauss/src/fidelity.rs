//! Which side of the compatibility switches to take (docs/reference.md §13): the workspace reproduces
//! the reference implementation's design choices, fixes its bugs by default, and gives every fix
//! a switch that restores the reference. [`Fidelity`] turns all of them at once: each parameter
//! type with such switches has a `with_fidelity` method (`cost::LogHessian::for_fidelity`,
//! `dynfit::EmParams`, `kl_lqr::StepKlParams`, `pi2::Pi2Params`, `pilqr::PilqrConfig`, …), and
//! the `pilqr` program's config has `fidelity = "reference"`.

use serde::{Deserialize, Serialize};

/// Which behaviour the compatibility switches take.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Fidelity {
    /// The reference's bugs fixed (the default): the exact log Hessian, the absolute EM stop
    /// test, the exact per-step dual search, PD retries that do not accumulate, a retried step 0,
    /// PI² retries that keep their increment. Switches that are design choices (where the
    /// default already is the reference's) are left as they are.
    #[default]
    Fixed,
    /// Every switch as the reference behaves, design choices included: what the golden tests
    /// run, and what reproduces the reference's numbers.
    Reference,
}

impl Fidelity {
    /// Whether this is [`Fidelity::Reference`].
    pub fn is_reference(self) -> bool {
        self == Fidelity::Reference
    }
}
