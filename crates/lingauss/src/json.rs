//! Reading and writing the JSON forms of this crate's types (see the crate docs for the layouts).
//!
//! Prefer these over calling `serde_json` directly: a malformed document gives a
//! [`LinGaussError::Json`] that names the path of the offending entry (`K[1][0][2]`), including
//! for type errors such as a NaN written as `null`, where serde alone gives only line and column.
//! Numbers are parsed with correct rounding, so a written file reads back bit-for-bit.

use std::io::Read;

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::error::{LinGaussError, Result};

fn with_path(e: serde_path_to_error::Error<serde_json::Error>) -> LinGaussError {
    let path = e.path().to_string();
    LinGaussError::Json {
        path,
        source: e.into_inner(),
    }
}

/// Parses a JSON document into `T` (policy, dynamics, samples, …), validating it.
pub fn from_str<T: DeserializeOwned>(text: &str) -> Result<T> {
    let mut de = serde_json::Deserializer::from_str(text);
    let value = serde_path_to_error::deserialize(&mut de).map_err(with_path)?;
    de.end()?;
    Ok(value)
}

/// Parses a JSON document from a reader (e.g. a file) into `T`, validating it.
pub fn from_reader<T: DeserializeOwned, R: Read>(reader: R) -> Result<T> {
    let mut text = String::new();
    let mut reader = reader;
    reader
        .read_to_string(&mut text)
        .map_err(|e| LinGaussError::Invalid {
            what: "JSON document".to_owned(),
            reason: format!("cannot be read: {e}"),
        })?;
    from_str(&text)
}

/// Writes `value` as pretty-printed JSON (numbers with round-trip precision).
pub fn to_string_pretty<T: Serialize>(value: &T) -> Result<String> {
    Ok(serde_json::to_string_pretty(value)?)
}
