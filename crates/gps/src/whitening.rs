//! Observation whitening, fitted once on the first batch and then frozen.

use faer::{Mat, MatRef};
use serde::{Deserialize, Serialize};

use crate::error::{check_finite, check_finite_mat, check_len, GpsError, Result};

/// The smallest standard deviation the whitening divides by (the reference's `1e-3`, which
/// keeps dimensions that do not move in the first batch finite).
pub const MIN_STD: f64 = 1e-3;

/// A diagonal affine map of the observations, `o ↦ o·S + c` with
/// `S = diag(1 / max(std(o), 1e-3))` and `c = −mean(o·S)`, computed from the first batch given
/// to [`Whitening::fit_once`] and never changed after (the reference computes it in the first
/// policy update only). Standard deviations divide by the number of samples (numpy's `std`).
/// Before the fit, [`Whitening::apply`] is the identity (the reference's `prob` before any
/// update).
///
/// Deserialising one checks it as [`Whitening::from_parts`] does.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawWhitening")]
pub struct Whitening {
    fitted: Option<Fitted>,
}

/// The serialised form of a [`Whitening`], not yet checked.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawWhitening {
    fitted: Option<Fitted>,
}

impl TryFrom<RawWhitening> for Whitening {
    type Error = GpsError;

    fn try_from(raw: RawWhitening) -> Result<Self> {
        match raw.fitted {
            None => Ok(Self::new()),
            Some(f) => Self::from_parts(f.scale, f.bias),
        }
    }
}

impl From<&Whitening> for RawWhitening {
    fn from(w: &Whitening) -> Self {
        Self {
            fitted: w.fitted.clone(),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Fitted {
    scale: Vec<f64>,
    bias: Vec<f64>,
}

impl Whitening {
    /// No whitening yet (the identity until the first fit).
    pub fn new() -> Self {
        Self::default()
    }

    /// A fitted whitening with the given diagonal `scale` and `bias`.
    pub fn from_parts(scale: Vec<f64>, bias: Vec<f64>) -> Result<Self> {
        check_len("whitening bias", scale.len(), bias.len())?;
        check_finite("whitening scale", &scale)?;
        check_finite("whitening bias", &bias)?;
        if scale.iter().any(|&s| s <= 0.0) {
            return Err(GpsError::Invalid(
                "whitening scales must be positive".into(),
            ));
        }
        Ok(Self {
            fitted: Some(Fitted { scale, bias }),
        })
    }

    /// Whether the whitening has been fitted (and is therefore frozen).
    pub fn is_fitted(&self) -> bool {
        self.fitted.is_some()
    }

    /// The diagonal of `S`, once fitted.
    pub fn scale(&self) -> Option<&[f64]> {
        self.fitted.as_ref().map(|f| f.scale.as_slice())
    }

    /// The offset `c`, once fitted.
    pub fn bias(&self) -> Option<&[f64]> {
        self.fitted.as_ref().map(|f| f.bias.as_slice())
    }

    /// Fits `S` and `c` to the observations `obs` (`n × d`, one sample per row) if this is the
    /// first fit; otherwise leaves them unchanged. Returns whether it fitted now.
    pub fn fit_once(&mut self, obs: MatRef<'_, f64>) -> Result<bool> {
        if self.fitted.is_some() {
            return Ok(false);
        }
        let (n, d) = (obs.nrows(), obs.ncols());
        if n == 0 {
            return Err(GpsError::Invalid(
                "whitening needs at least one sample".into(),
            ));
        }
        check_finite_mat("observations", obs)?;
        let mut scale = Vec::with_capacity(d);
        let mut bias = Vec::with_capacity(d);
        for j in 0..d {
            let col = obs.col(j);
            let mean = col.iter().sum::<f64>() / n as f64;
            let var = col.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n as f64;
            let s = 1.0 / var.sqrt().max(MIN_STD);
            scale.push(s);
            bias.push(-(col.iter().map(|v| v * s).sum::<f64>() / n as f64));
        }
        self.fitted = Some(Fitted { scale, bias });
        Ok(true)
    }

    /// `obs·S + c` (`n × d`, one sample per row); a copy of `obs` before the fit.
    pub fn apply(&self, obs: MatRef<'_, f64>) -> Result<Mat<f64>> {
        let Some(f) = &self.fitted else {
            return Ok(obs.to_owned());
        };
        check_len("observation width", f.scale.len(), obs.ncols())?;
        Ok(Mat::from_fn(obs.nrows(), obs.ncols(), |i, j| {
            obs[(i, j)] * f.scale[j] + f.bias[j]
        }))
    }

    /// The observation width of a fitted whitening.
    pub(crate) fn dim(&self) -> Option<usize> {
        self.fitted.as_ref().map(|f| f.scale.len())
    }
}
