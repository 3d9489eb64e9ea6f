//! The network policy (an [`Mlp`] behind its [`Whitening`], with its diagonal action variance)
//! and its JSON form.

use faer::{Mat, MatRef};
use serde::{Deserialize, Serialize};

use crate::error::{check_finite, check_finite_mat, check_len, GpsError, Result};
use crate::whitening::RawWhitening;
use crate::{Mlp, Whitening};

/// The reference's initial variance of the global policy's actions (`init_var`), before its
/// first update sets it from the target precisions ([`crate::policy_variance`]).
pub const INIT_VAR: f64 = 0.1;

/// The global policy: mean `û = MLP(o·S + c)`, the network applied to whitened observations,
/// and a diagonal action variance `var` (`dU`), so that it can be sampled as
/// `u = û + diag(√var)·ε`, `ε ~ N(0, I)` (the reference's `PolicyTf.act`).
///
/// Its serde form is the JSON form of [`NetworkPolicy::to_json`] (so it can sit inside a
/// checkpoint); reading it checks every shape and value.
#[derive(Clone, Debug, PartialEq)]
pub struct NetworkPolicy {
    net: Mlp,
    whitening: Whitening,
    variance: Vec<f64>,
}

/// One layer in the JSON form: `weight` row by row (`n_out` rows of `n_in` numbers) and `bias`.
#[derive(Serialize, Deserialize)]
struct LayerJson {
    weight: Vec<Vec<f64>>,
    bias: Vec<f64>,
}

/// The JSON form of a [`NetworkPolicy`].
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PolicyJson {
    sizes: Vec<usize>,
    layers: Vec<LayerJson>,
    whitening: RawWhitening,
    /// The action variance (`dU`); a file without it reads as [`INIT_VAR`] in every entry.
    #[serde(default)]
    variance: Option<Vec<f64>>,
}

impl NetworkPolicy {
    /// The policy of `net` with no whitening yet (it is fitted by the first [`crate::train()`])
    /// and the variance [`INIT_VAR`] on every action.
    pub fn new(net: Mlp) -> Self {
        let du = net.output_dim();
        Self {
            net,
            whitening: Whitening::new(),
            variance: vec![INIT_VAR; du],
        }
    }

    /// The policy of `net` behind a given whitening (of the network's input width), variance
    /// [`INIT_VAR`].
    pub fn with_whitening(net: Mlp, whitening: Whitening) -> Result<Self> {
        if let Some(d) = whitening.dim() {
            check_len("whitening width", net.input_dim(), d)?;
        }
        let du = net.output_dim();
        Ok(Self {
            net,
            whitening,
            variance: vec![INIT_VAR; du],
        })
    }

    /// The diagonal action variance `var` (`dU`).
    pub fn variance(&self) -> &[f64] {
        &self.variance
    }

    /// Sets the action variance (`dU` finite positive entries, e.g. from
    /// [`crate::policy_variance`]); [`GpsError::Shape`] / [`GpsError::Invalid`] otherwise.
    pub fn set_variance(&mut self, variance: Vec<f64>) -> Result<()> {
        check_variance(self.net.output_dim(), &variance)?;
        self.variance = variance;
        Ok(())
    }

    /// The action covariances `diag(var)` of `n` samples, as the linearisation takes them
    /// ([`crate::PolicyFitData::pol_sig`]).
    pub fn covariances(&self, n: usize) -> Vec<Mat<f64>> {
        let d = self.variance.len();
        let sig = Mat::from_fn(d, d, |i, j| if i == j { self.variance[i] } else { 0.0 });
        vec![sig; n]
    }

    /// One noisy action for one raw observation `obs` (`dO`) and standard-normal noise `eps`
    /// (`dU`), written into `u` (`dU`): `u = û(obs) + diag(√var)·ε` (the reference's `act`
    /// with its noise). Errors: [`GpsError::Shape`] on lengths that disagree,
    /// [`GpsError::NonFinite`] on a NaN or infinity in `obs` or `eps`.
    pub fn act_noisy_into(&self, obs: &[f64], eps: &[f64], u: &mut [f64]) -> Result<()> {
        let du = self.net.output_dim();
        check_len("noise length", du, eps.len())?;
        check_len("action length", du, u.len())?;
        check_finite("noise", eps)?;
        let o = MatRef::from_row_major_slice(obs, 1, obs.len());
        let mean = self.act(o)?;
        for (i, ui) in u.iter_mut().enumerate() {
            *ui = mean[(0, i)] + self.variance[i].sqrt() * eps[i];
        }
        Ok(())
    }

    /// The network.
    pub fn net(&self) -> &Mlp {
        &self.net
    }

    /// The network, mutable.
    pub fn net_mut(&mut self) -> &mut Mlp {
        &mut self.net
    }

    /// The observation whitening.
    pub fn whitening(&self) -> &Whitening {
        &self.whitening
    }

    pub(crate) fn parts_mut(&mut self) -> (&mut Mlp, &mut Whitening) {
        (&mut self.net, &mut self.whitening)
    }

    /// The mean actions `Û` (`B × dU`) for raw observations `obs` (`B × dO`, one per row).
    pub fn act(&self, obs: MatRef<'_, f64>) -> Result<Mat<f64>> {
        check_len("observation batch width", self.net.input_dim(), obs.ncols())?;
        check_finite_mat("observations", obs)?;
        let x = self.whitening.apply(obs)?;
        self.net.forward(x.as_ref())
    }

    /// The control of a rollout on the state (the observation of the low-dimensional tasks):
    /// the closure `control(t, x_t, u_t)` of `tasks::run` writing
    /// `u_t = û(x_t) + diag(√var)·ε_t`, `ε_t` row `t` of the stored noise `eps` (`T × dU`).
    ///
    /// Errors: [`GpsError::Shape`] unless `eps` has `dU` columns. A step the policy cannot act
    /// on (`t ≥ T`, a state of the wrong width or with a NaN) gets NaN actions, which the
    /// physics step rejects with its own error.
    pub fn state_feedback<'a>(
        &'a self,
        eps: MatRef<'a, f64>,
    ) -> Result<impl FnMut(usize, &[f64], &mut [f64]) + 'a> {
        let du = self.net.output_dim();
        check_len("noise columns (dU)", du, eps.ncols())?;
        let mut e = vec![0.0; du];
        Ok(move |t: usize, x: &[f64], u: &mut [f64]| {
            let ok = t < eps.nrows() && {
                for (i, v) in e.iter_mut().enumerate() {
                    *v = eps[(t, i)];
                }
                self.act_noisy_into(x, &e, u).is_ok()
            };
            if !ok {
                u.fill(f64::NAN);
            }
        })
    }

    /// The JSON form: `{"sizes": [...], "layers": [{"weight": [[row]…], "bias": [...]}, …],
    /// "whitening": {"fitted": null | {"scale": [...], "bias": [...]}}, "variance": [...]}`. Numbers are written
    /// in the shortest form that reads back to the same `f64` (serde_json's `float_roundtrip`,
    /// on in the workspace), so [`NetworkPolicy::from_json`] restores every bit. Non-finite
    /// parameters (a diverged training) are an error, not `null`s.
    pub fn to_json(&self) -> Result<String> {
        Ok(serde_json::to_string(&self.to_raw()?)?)
    }

    fn to_raw(&self) -> Result<PolicyJson> {
        check_finite("network parameters", self.net.params())?;
        let layers = (0..self.net.num_layers())
            .map(|l| {
                let w = self.net.w(l);
                LayerJson {
                    weight: (0..w.nrows())
                        .map(|i| (0..w.ncols()).map(|j| w[(i, j)]).collect())
                        .collect(),
                    bias: self.net.b(l).to_vec(),
                }
            })
            .collect();
        let json = PolicyJson {
            sizes: self.net.sizes().to_vec(),
            layers,
            whitening: RawWhitening::from(&self.whitening),
            variance: Some(self.variance.clone()),
        };
        Ok(json)
    }

    /// Reads [`NetworkPolicy::to_json`]'s form back, checking every shape and value.
    pub fn from_json(text: &str) -> Result<Self> {
        Self::from_raw(serde_json::from_str(text)?)
    }

    fn from_raw(json: PolicyJson) -> Result<Self> {
        let sizes = json.sizes;
        if sizes.len() < 2 {
            return Err(GpsError::Invalid("an MLP needs at least two sizes".into()));
        }
        check_len("number of layers", sizes.len() - 1, json.layers.len())?;
        let mut params = Vec::new();
        for (l, layer) in json.layers.iter().enumerate() {
            let (n_in, n_out) = (sizes[l], sizes[l + 1]);
            check_len("weight rows", n_out, layer.weight.len())?;
            for row in &layer.weight {
                check_len("weight columns", n_in, row.len())?;
            }
            check_len("bias length", n_out, layer.bias.len())?;
            for j in 0..n_in {
                params.extend(layer.weight.iter().map(|row| row[j]));
            }
            params.extend_from_slice(&layer.bias);
        }
        let net = Mlp::from_params(&sizes, params)?;
        let mut policy = Self::with_whitening(net, Whitening::try_from(json.whitening)?)?;
        if let Some(v) = json.variance {
            policy.set_variance(v)?;
        }
        Ok(policy)
    }
}

/// `Err` unless `var` has `du` finite positive entries.
fn check_variance(du: usize, var: &[f64]) -> Result<()> {
    check_len("policy variance length", du, var.len())?;
    check_finite("policy variance", var)?;
    if var.iter().any(|&v| v <= 0.0) {
        return Err(GpsError::Invalid(
            "the policy variance must be positive".into(),
        ));
    }
    Ok(())
}

/// The serde form is [`NetworkPolicy::to_json`]'s (for embedding in a checkpoint).
impl Serialize for NetworkPolicy {
    fn serialize<S: serde::Serializer>(&self, s: S) -> core::result::Result<S::Ok, S::Error> {
        self.to_raw()
            .map_err(serde::ser::Error::custom)?
            .serialize(s)
    }
}

/// Reads [`NetworkPolicy::to_json`]'s form with [`NetworkPolicy::from_json`]'s checks.
impl<'de> Deserialize<'de> for NetworkPolicy {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> core::result::Result<Self, D::Error> {
        Self::from_raw(PolicyJson::deserialize(d)?).map_err(serde::de::Error::custom)
    }
}
