//! The network policy (an [`Mlp`] behind its [`Whitening`]) and its JSON form.

use faer::{Mat, MatRef};
use serde::{Deserialize, Serialize};

use crate::error::{check_finite, check_finite_mat, check_len, GpsError, Result};
use crate::whitening::RawWhitening;
use crate::{Mlp, Whitening};

/// The global policy's mean: `û = MLP(o·S + c)`, the network applied to whitened
/// observations.
#[derive(Clone, Debug, PartialEq)]
pub struct NetworkPolicy {
    net: Mlp,
    whitening: Whitening,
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
}

impl NetworkPolicy {
    /// The policy of `net` with no whitening yet (it is fitted by the first [`crate::train()`]).
    pub fn new(net: Mlp) -> Self {
        Self {
            net,
            whitening: Whitening::new(),
        }
    }

    /// The policy of `net` behind a given whitening (of the network's input width).
    pub fn with_whitening(net: Mlp, whitening: Whitening) -> Result<Self> {
        if let Some(d) = whitening.dim() {
            check_len("whitening width", net.input_dim(), d)?;
        }
        Ok(Self { net, whitening })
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

    /// The JSON form: `{"sizes": [...], "layers": [{"weight": [[row]…], "bias": [...]}, …],
    /// "whitening": {"fitted": null | {"scale": [...], "bias": [...]}}}`. Numbers are written
    /// in the shortest form that reads back to the same `f64` (serde_json's `float_roundtrip`,
    /// on in the workspace), so [`NetworkPolicy::from_json`] restores every bit. Non-finite
    /// parameters (a diverged training) are an error, not `null`s.
    pub fn to_json(&self) -> Result<String> {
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
        };
        Ok(serde_json::to_string(&json)?)
    }

    /// Reads [`NetworkPolicy::to_json`]'s form back, checking every shape and value.
    pub fn from_json(text: &str) -> Result<Self> {
        let json: PolicyJson = serde_json::from_str(text)?;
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
        Self::with_whitening(net, Whitening::try_from(json.whitening)?)
    }
}
