//! Criterion benchmarks of pilqr live in this package's `[[bench]]` targets; run them with
//! `make bench` or `cargo bench -p pilqr-benches`. This library target is empty.
