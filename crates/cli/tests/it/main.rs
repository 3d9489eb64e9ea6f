//! Integration tests of the `pilqr` program in one binary (each test runs the built binary,
//! `CARGO_BIN_EXE_pilqr`): the commands end to end on tiny budgets, `pilqr update` on the
//! offline toy example, and the README's quick-start commands.

mod cli;
mod offline_example;
mod readme;
