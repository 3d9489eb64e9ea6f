//! Integration tests of the `pilqr` program in one binary (each test runs the built binary,
//! `CARGO_BIN_EXE_pilqr`): the commands end to end on tiny budgets, `pilqr update` on the
//! offline toy example, the README's quick-start commands, and the repository's citations of
//! its own documents.

mod cli;
mod common;
mod doc_citations;
mod mdgps;
mod offline_example;
mod readme;
mod reproduce;
