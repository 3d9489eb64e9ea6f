//! The one error type of this crate.

use lingauss::LinGaussError;

/// Everything that can go wrong when configuring or evaluating a cost.
///
/// `what` names the offending field or argument (`x`, `u`, `wp`, `state.indices`, `bilinear.S`,
/// …); `row`/`col`/`position` say where in it (for trajectory inputs `row` is the time step).
/// Errors from inside a [`CostSum`](crate::CostSum) are wrapped in [`CostError::Term`], errors
/// from a batch evaluation in [`CostError::Sample`], so the full path to a bad entry is kept.
#[derive(Debug, thiserror::Error)]
pub enum CostError {
    /// An array does not have the expected length or shape.
    #[error("{what}: expected shape {expected}, found {found}")]
    Shape {
        /// Field or argument (with its index path).
        what: String,
        /// Expected shape, e.g. `[10, 4]`.
        expected: String,
        /// Shape found.
        found: String,
    },
    /// A NaN or infinite entry.
    #[error("{what}: non-finite value {value} at [{row}, {col}]")]
    NonFinite {
        /// Field or argument.
        what: String,
        /// Row of the entry (time step for trajectory inputs; 0 for vectors and scalars).
        row: usize,
        /// Column of the entry (0 for scalars).
        col: usize,
        /// The offending value.
        value: f64,
    },
    /// An index list refers to a dimension that does not exist.
    #[error("{what}[{position}] = {index} is out of range (dimension {bound})")]
    IndexOutOfRange {
        /// Field holding the index list.
        what: String,
        /// Position of the bad entry in the list.
        position: usize,
        /// The index found.
        index: usize,
        /// The dimension it must be below.
        bound: usize,
    },
    /// A well-formed value that cannot be used (negative weight, `alpha ≤ 0`, empty sum,
    /// waypoints out of order, …).
    #[error("{what}: {reason}")]
    Invalid {
        /// Field or argument.
        what: String,
        /// Why it cannot be used.
        reason: String,
    },
    /// An error inside term `index` of a [`CostSum`](crate::CostSum).
    #[error("sum.terms[{index}]: {source}")]
    Term {
        /// Position of the term in the sum.
        index: usize,
        /// What went wrong in it.
        #[source]
        source: Box<CostError>,
    },
    /// An error while evaluating sample `n` of a batch ([`eval_samples`](crate::eval_samples)).
    #[error("sample {n}: {source}")]
    Sample {
        /// Sample index.
        n: usize,
        /// What went wrong.
        #[source]
        source: Box<CostError>,
    },
    /// The assembled derivatives were rejected by [`lingauss::CostDerivatives::new`]
    /// (e.g. an overflow produced a non-finite value).
    #[error("cost derivatives: {0}")]
    Derivatives(#[from] LinGaussError),
}

/// Result alias of this crate.
pub type Result<T, E = CostError> = core::result::Result<T, E>;

/// Checks a finite scalar.
pub(crate) fn check_finite_scalar(what: &str, value: f64) -> Result<()> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(CostError::NonFinite {
            what: what.to_owned(),
            row: 0,
            col: 0,
            value,
        })
    }
}

/// Checks a finite, non-negative scalar.
pub(crate) fn check_nonneg_scalar(what: &str, value: f64) -> Result<()> {
    check_finite_scalar(what, value)?;
    if value < 0.0 {
        return Err(CostError::Invalid {
            what: what.to_owned(),
            reason: format!("must be ≥ 0, found {value}"),
        });
    }
    Ok(())
}

/// Checks a length.
pub(crate) fn check_len(what: &str, found: usize, expected: usize) -> Result<()> {
    if found != expected {
        return Err(CostError::Shape {
            what: what.to_owned(),
            expected: format!("[{expected}]"),
            found: format!("[{found}]"),
        });
    }
    Ok(())
}

/// Checks a matrix shape.
pub(crate) fn check_shape(
    what: &str,
    found: (usize, usize),
    expected: (usize, usize),
) -> Result<()> {
    if found != expected {
        return Err(CostError::Shape {
            what: what.to_owned(),
            expected: format!("[{}, {}]", expected.0, expected.1),
            found: format!("[{}, {}]", found.0, found.1),
        });
    }
    Ok(())
}

/// Checks that every entry of a slice is finite (`row` is reported, `col` is the position).
pub(crate) fn check_finite_slice(what: &str, row: usize, v: &[f64]) -> Result<()> {
    for (col, &value) in v.iter().enumerate() {
        if !value.is_finite() {
            return Err(CostError::NonFinite {
                what: what.to_owned(),
                row,
                col,
                value,
            });
        }
    }
    Ok(())
}

/// Checks that every entry of a slice is finite and non-negative.
pub(crate) fn check_nonneg_slice(what: &str, row: usize, v: &[f64]) -> Result<()> {
    check_finite_slice(what, row, v)?;
    for (col, &value) in v.iter().enumerate() {
        if value < 0.0 {
            return Err(CostError::Invalid {
                what: format!("{what}[{row}][{col}]"),
                reason: format!("weights must be ≥ 0, found {value}"),
            });
        }
    }
    Ok(())
}

/// Checks that every entry of a matrix is finite.
pub(crate) fn check_finite_mat(what: &str, a: faer::MatRef<'_, f64>) -> Result<()> {
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            let value = a[(i, j)];
            if !value.is_finite() {
                return Err(CostError::NonFinite {
                    what: what.to_owned(),
                    row: i,
                    col: j,
                    value,
                });
            }
        }
    }
    Ok(())
}

/// Checks an index list against a dimension.
pub(crate) fn check_indices(what: &str, idx: &[usize], bound: usize) -> Result<()> {
    for (position, &index) in idx.iter().enumerate() {
        if index >= bound {
            return Err(CostError::IndexOutOfRange {
                what: what.to_owned(),
                position,
                index,
                bound,
            });
        }
    }
    Ok(())
}

/// As [`check_len`], naming the field only on failure (no allocation on success).
pub(crate) fn check_len_lazy(
    what: impl FnOnce() -> String,
    found: usize,
    expected: usize,
) -> Result<()> {
    if found != expected {
        return check_len(&what(), found, expected);
    }
    Ok(())
}

/// As [`check_shape`], naming the field only on failure.
pub(crate) fn check_shape_lazy(
    what: impl FnOnce() -> String,
    found: (usize, usize),
    expected: (usize, usize),
) -> Result<()> {
    if found != expected {
        return check_shape(&what(), found, expected);
    }
    Ok(())
}

/// As [`check_finite_slice`], naming the field only on failure.
pub(crate) fn check_finite_slice_lazy(
    what: impl FnOnce() -> String,
    row: usize,
    v: &[f64],
) -> Result<()> {
    if v.iter().all(|x| x.is_finite()) {
        return Ok(());
    }
    check_finite_slice(&what(), row, v)
}

/// As [`check_finite_mat`], naming the field only on failure.
pub(crate) fn check_finite_mat_lazy(
    what: impl FnOnce() -> String,
    a: faer::MatRef<'_, f64>,
) -> Result<()> {
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            if !a[(i, j)].is_finite() {
                return check_finite_mat(&what(), a);
            }
        }
    }
    Ok(())
}
