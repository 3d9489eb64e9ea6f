//! Helpers every test module of the binary shares: run the built `pilqr`, fresh temporary
//! folders, the success and failure checks, and the reproducible numbers of a run's log.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The built program.
pub fn pilqr() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pilqr"))
}

/// A fresh, empty folder under the system temp dir.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pilqr-it-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs a command that must succeed; its output.
pub fn run_ok(cmd: &mut Command) -> Output {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{cmd:?} failed:\nstdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs a command that must fail with a clear message: non-zero exit, an `error:` line
/// containing `needle`, no panic or backtrace.
pub fn run_err(cmd: &mut Command, needle: &str) {
    let out = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{cmd:?} should fail");
    assert!(err.contains("error"), "no error line: {err}");
    assert!(err.contains(needle), "message lacks `{needle}`: {err}");
    assert!(
        !err.contains("panicked") && !err.contains("backtrace"),
        "panic: {err}"
    );
}

/// A JSON file.
pub fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// `log.csv` without the wall-time column (the only non-reproducible number).
pub fn log_numbers(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("log.csv"))
        .unwrap()
        .lines()
        .map(|l| l.rsplit_once(',').unwrap().0.to_owned())
        .collect()
}
