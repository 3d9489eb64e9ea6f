//! # pilqr — the command-line program
//!
//! Trains TVLG controllers with PILQR, LQR-FLM or PI² on the simulated tasks, runs the
//! paper's comparison, applies one offline update to samples logged elsewhere (a real robot),
//! replays actions or policies, and evaluates policies. `pilqr <command> --help` explains
//! every option. Parsing and reporting live here; the numerics are the library crates'.

#![forbid(unsafe_code)]

mod cmd;
mod config;
mod experiment;
mod output;
mod progress;
mod provenance;
mod report;

use clap::{Parser, Subcommand};

/// Trajectory-centric RL on contact-rich tasks: PILQR, LQR-FLM and PI².
#[derive(Parser, Debug)]
#[command(name = "pilqr", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train controllers on a task and write runs/NAME (config, log, plots, checkpoints).
    Train(cmd::train::Args),
    /// The paper's comparison: several algorithms, same budget, seeds and initial controller.
    Compare(cmd::compare::Args),
    /// The same actions or policy noise on every physics engine (and MuJoCo's stored
    /// trajectories), side by side: state differences, contacts, throughput.
    CompareBackends(cmd::compare_backends::Args),
    /// One offline iteration on samples logged elsewhere (the real-robot workflow).
    Update(cmd::update::Args),
    /// Run an action sequence or a policy from a condition and write the states.
    Rollout(cmd::rollout::Args),
    /// Success rate and metric distribution of a policy on seeded episodes.
    Eval(cmd::eval::Args),
    /// The paper's comparisons on every task and engine at the paper's budgets, and
    /// docs/RESULTS.md from them (`make reproduce`).
    Reproduce(cmd::reproduce::Args),
    /// Print the full default configuration of a task and algorithm (TOML, commented).
    Config(cmd::config::Args),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Train(a) => cmd::train::run(a),
        Command::Compare(a) => cmd::compare::run(a),
        Command::CompareBackends(a) => cmd::compare_backends::run(a),
        Command::Update(a) => cmd::update::run(a),
        Command::Rollout(a) => cmd::rollout::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Reproduce(a) => cmd::reproduce::run(a),
        Command::Config(a) => cmd::config::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", output::error_text(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    #[test]
    fn the_command_line_definition_is_consistent() {
        super::Cli::command().debug_assert();
    }
}
