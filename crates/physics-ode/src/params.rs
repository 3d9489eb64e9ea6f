//! Engine settings that the engine-neutral [`physics::Scene`] does not carry.

pub use physics::DampingScheme;
use physics::{PhysicsError, Result};

/// How the gyroscopic torque `−ω × I ω` of each ODE body enters the step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum GyroscopicScheme {
    /// Explicit: the torque `−ω × (R I Rᵀ) ω` at the start of the step is added to every
    /// body (ODE's own term switched off). Classic Newton–Euler, consistent with MuJoCo's
    /// Euler step, which evaluates the velocity-product bias explicitly; a body spinning about
    /// a fixed hinge keeps `J q̇` exactly, whatever its principal axes. The default.
    #[default]
    Explicit,
    /// ODE's built-in implicit term (Lacoursière 2006): more stable for fast-spinning
    /// asymmetric free bodies, but it perturbs the rotation about the spin axis itself; a
    /// hinge about a non-principal axis then changes its rate by ≈ 4e-8 per step at
    /// `h ω = 0.006` (2e-5 over 500 free steps), an error MuJoCo does not have. On driven
    /// chains the two schemes agree to 0.1 % of their discretisation error (3-D chain, 5 s:
    /// 1.50e-3 vs 1.50e-3 rad from the converged solution at h = 0.002).
    Implicit,
}

/// Settings of [`crate::OdeEngine`]. `OdeParams::default()` is the recommended configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdeParams {
    /// Implicit or explicit joint damping. Default [`DampingScheme::Implicit`].
    pub damping: DampingScheme,
    /// How gyroscopic torques are integrated. Default [`GyroscopicScheme::Explicit`].
    pub gyroscopic: GyroscopicScheme,
    /// Constraint force mixing of contact rows (`dContactSoftCFM`), m/s per N. Default `1e-6`.
    ///
    /// It regularises the contact LCP (a box resting on a plane has 4 contact rows for 3
    /// constrained degrees of freedom; without CFM Dantzig's pivoting is singular) while
    /// leaving the contact essentially rigid: the row reads `J v⁺ + cfm λ = erp·depth / h`, so
    /// at rest a contact force `λ` leaves a depth of `h cfm λ / erp` (≈ 4e-7 m for 10 N at
    /// `h = 0.002` and the default ERP 0.048), and the term `cfm / h` (5e-4 at `h = 0.002`)
    /// is small against `J M⁻¹ Jᵀ` (≥ 1e-2 for bodies up to 100 kg). The softness of MuJoCo's
    /// contact is reproduced by the ERP (`contact.erp(h)`, docs/tasks.md §0.6-4), not by CFM.
    pub contact_cfm: f64,
    /// Minimum incoming normal speed for restitution (`bounce_vel`), m/s. Default `0.01`:
    /// slower impacts are plastic, so resting contacts do not jitter. Only used when the
    /// scene's restitution is positive.
    pub bounce_velocity: f64,
    /// The world's error-reduction parameter (`dWorldSetERP`): the fraction of a joint's
    /// positional drift corrected per step, also the ERP of joint stops. Default `0.2`
    /// (ODE's default).
    pub joint_erp: f64,
    /// The world's constraint force mixing (`dWorldSetCFM`) used by the hinge and slider rows
    /// and the stops. Default `1e-10` (ODE's double-precision default); it softens joints by
    /// `cfm / h`, which shows as a relative mass-matrix error of order `1e-8`.
    pub joint_cfm: f64,
    /// Integrate body rotations exactly (`dBodySetFiniteRotationMode`): a body spinning at
    /// `ω` turns by `h |ω|` per step, so an unconstrained hinge follows `q⁺ = q + h q̇⁺` like
    /// MuJoCo's Euler step. ODE's default infinitesimal update turns it by
    /// `2 atan(h |ω| / 2)`. Default `true`.
    pub finite_rotation: bool,
    /// Honour the scene's contact margin (MuJoCo semantics: a pair touches when closer than
    /// `margin`, and the contact holds it at distance `margin`) by inflating every geom by
    /// `margin / 2` for collision: exact for spheres, capsules and planes; boxes and cylinders
    /// grow with sharp instead of rounded edges. `false` ignores the margin (contacts at
    /// overlap only). Default `true`.
    pub inflate_margin: bool,
}

impl Default for OdeParams {
    fn default() -> Self {
        Self {
            damping: DampingScheme::Implicit,
            gyroscopic: GyroscopicScheme::Explicit,
            contact_cfm: 1e-6,
            bounce_velocity: 0.01,
            joint_erp: 0.2,
            joint_cfm: 1e-10,
            finite_rotation: true,
            inflate_margin: true,
        }
    }
}

impl OdeParams {
    /// Checks the settings (finite, in range); reported as an invalid scene item `OdeParams.*`.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str, x: f64, rule: &str| PhysicsError::InvalidScene {
            what: format!("OdeParams.{what}"),
            reason: format!("{x} must be {rule}"),
        };
        if !(self.contact_cfm.is_finite() && self.contact_cfm >= 0.0) {
            return Err(bad("contact_cfm", self.contact_cfm, "finite and >= 0"));
        }
        if !(self.bounce_velocity.is_finite() && self.bounce_velocity >= 0.0) {
            return Err(bad(
                "bounce_velocity",
                self.bounce_velocity,
                "finite and >= 0",
            ));
        }
        if !(self.joint_erp >= 0.0 && self.joint_erp <= 1.0) {
            return Err(bad("joint_erp", self.joint_erp, "in [0, 1]"));
        }
        if !(self.joint_cfm.is_finite() && self.joint_cfm >= 0.0) {
            return Err(bad("joint_cfm", self.joint_cfm, "finite and >= 0"));
        }
        Ok(())
    }

    /// The implicit share `c_i` of a joint damping `c`.
    pub(crate) fn implicit_damping(&self, c: f64) -> f64 {
        match self.damping {
            DampingScheme::Implicit => c,
            DampingScheme::Explicit => 0.0,
        }
    }
}
