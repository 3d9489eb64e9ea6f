//! Shared harness of pilqr's fuzz targets.
//!
//! Every target in `fuzz_targets/` is a thin `fuzz_target!` wrapper around one of these helpers,
//! so adding a target is one file there plus one `[[bin]]` entry in `Cargo.toml`. A panic
//! anywhere — in the parser, in a validated constructor, in an accessor, or in one of the checks
//! below — is a bug.

use serde::de::DeserializeOwned;
use serde::Serialize;

/// Feeds `data` to `serde_json` as a `T` (as UTF-8 text when the bytes are valid UTF-8, as raw
/// bytes otherwise). Parse errors are fine: rejecting bad input is the validators' job. When
/// parsing succeeds, the value is exercised with `exercise`, serialised, parsed again and
/// serialised again; the round trip must succeed and give identical JSON (every f64 bit for
/// bit), and the re-parsed value is exercised too.
pub fn json_round_trip<T, F>(data: &[u8], exercise: F)
where
    T: Serialize + DeserializeOwned,
    F: Fn(&T),
{
    let parsed = match std::str::from_utf8(data) {
        Ok(text) => serde_json::from_str::<T>(text),
        Err(_) => serde_json::from_slice::<T>(data),
    };
    let Ok(first) = parsed else { return };
    exercise(&first);
    let text1 = serde_json::to_string(&first).expect("serialising a parsed value failed");
    let second: T = match serde_json::from_str(&text1) {
        Ok(v) => v,
        Err(e) => panic!(
            "the value's own JSON does not parse back: {e}\n  input: {}\n  own JSON: {text1}",
            lossy(data)
        ),
    };
    exercise(&second);
    let text2 = serde_json::to_string(&second).expect("serialising a re-parsed value failed");
    assert!(
        text1 == text2,
        "JSON round trip not identical\n  input: {}\n  first: {text1}\n  second: {text2}",
        lossy(data)
    );
}

/// The input for panic messages (truncated, lossy UTF-8).
fn lossy(data: &[u8]) -> String {
    let s = String::from_utf8_lossy(data);
    if s.len() > 2000 {
        let mut end = 2000;
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        format!("{}… ({} bytes)", &s[..end], data.len())
    } else {
        s.into_owned()
    }
}

/// `len` copies of `v` as a column (test vectors for accessors such as `act`).
pub fn filled(len: usize, v: f64) -> faer::Col<f64> {
    faer::Col::from_fn(len, |_| v)
}
