//! The checked-in bindings are what bindgen generates from the shim header today (run with
//! `--features bindgen`; `make test` does). On a mismatch, run `vendor-sys/bullet-sys/regenerate.sh`.
#![cfg(feature = "bindgen")]

#[test]
fn bindings_up_to_date() {
    let generated = include_str!(concat!(env!("OUT_DIR"), "/bindings.rs"));
    let checked_in = include_str!("../src/bindings.rs");
    // The checked-in file is the generated one behind a provenance header of `//` lines.
    let body = checked_in
        .split_once("\n\n")
        .map(|(_, body)| body)
        .unwrap_or(checked_in);
    assert!(
        body == generated,
        "src/bindings.rs is out of date with ffi/bullet/pilqr_bullet.h: run vendor-sys/bullet-sys/regenerate.sh"
    );
}
