//! `pilqr train --algo mdgps-lqr-flm` end to end on the reacher at a tiny budget (2 conditions,
//! 2 samples, a small network, few Adam steps): every output, resume bit-identical, the same
//! numbers on 1 and 2 threads, on-policy sampling, `pilqr eval` running the network, and the
//! user errors.

use std::path::{Path, PathBuf};
use std::process::Output;

use crate::common::*;

/// A tiny MDGPS config: a 16-8-8-2 network, 60 Adam steps per update, 3 test episodes.
fn tiny_config(dir: &Path, on_policy: bool) -> PathBuf {
    tiny_config_of(dir, "mdgps-lqr-flm", on_policy)
}

fn tiny_config_of(dir: &Path, algo: &str, on_policy: bool) -> PathBuf {
    // PI²'s weighted covariances need more samples than controls.
    let samples = if algo == "mdgps-pi2" { 6 } else { 2 };
    let path = dir.join(format!("tiny-{algo}-{on_policy}.toml"));
    let text = format!(
        "task = \"reacher\"\nalgo = \"{algo}\"\nconditions = [0, 3]\nsamples = {samples}\n\
         seed = 4\n[mdgps]\nhidden = [8, 8]\nsample_on_policy = {on_policy}\n\
         test_episodes = 3\n[mdgps.train]\niterations = 60\n"
    );
    std::fs::write(&path, text).unwrap();
    path
}

fn train(config: &Path, out: &Path, iterations: usize, threads: usize) -> Output {
    run_ok(
        pilqr()
            .args(["train", "--quiet", "--config"])
            .arg(config)
            .args(["--iterations", &iterations.to_string()])
            .args(["--threads", &threads.to_string(), "--out"])
            .arg(out),
    )
}

fn text(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap()
}

fn summary_conditions(dir: &Path) -> serde_json::Value {
    let v: serde_json::Value = serde_json::from_str(&text(&dir.join("summary.json"))).unwrap();
    v["conditions"].clone()
}

#[test]
fn mdgps_train_resume_threads_and_eval() {
    let dir = temp_dir("mdgps-train");
    let cfg = tiny_config(&dir, false);
    let straight = dir.join("straight");
    train(&cfg, &straight, 3, 1);
    for f in [
        "config.toml",
        "log.csv",
        "summary.json",
        "policy.json",
        "network.json",
        "network-test.csv",
        "mdgps-reports.json",
        "network-000.json",
        "network-003.json",
        "policy-003.json",
        "checkpoint.json",
    ] {
        assert!(straight.join(f).exists(), "missing {f}");
    }
    assert_eq!(
        log_numbers(&straight).len(),
        1 + 3 * 2,
        "header + 3 × 2 rows"
    );
    let tests = text(&straight.join("network-test.csv"));
    assert_eq!(
        tests.lines().count(),
        1 + 3,
        "header + a row per iteration: {tests}"
    );
    assert!(
        tests.lines().nth(3).unwrap().starts_with("2,12,3,"),
        "{tests}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&text(&straight.join("summary.json"))).unwrap();
    assert_eq!(summary["network_test"]["iteration"], 2);
    let reports: serde_json::Value =
        serde_json::from_str(&text(&straight.join("mdgps-reports.json"))).unwrap();
    assert_eq!(reports.as_array().map(Vec::len), Some(3));
    assert!(reports[0]["catch_up_loss"].is_array() && reports[1]["catch_up_loss"].is_null());

    // Two threads: the same numbers.
    let two = dir.join("two");
    train(&cfg, &two, 3, 2);
    assert_eq!(
        text(&straight.join("network.json")),
        text(&two.join("network.json"))
    );
    assert_eq!(log_numbers(&straight), log_numbers(&two));

    // Two iterations, then resume to three: the same numbers.
    let resumed = dir.join("resumed");
    train(&cfg, &resumed, 2, 1);
    run_ok(
        pilqr()
            .args(["train", "--resume", "--iterations", "3", "--quiet", "--out"])
            .arg(&resumed),
    );
    for f in ["network.json", "policy.json", "network-test.csv"] {
        assert!(
            text(&straight.join(f)) == text(&resumed.join(f)),
            "{f} differs"
        );
    }
    let state = |d: &Path| -> serde_json::Value {
        serde_json::from_str::<serde_json::Value>(&text(&d.join("checkpoint.json"))).unwrap()
            ["mdgps"]
            .clone()
    };
    assert!(
        state(&straight) == state(&resumed),
        "the MDGPS state differs"
    );
    assert_eq!(log_numbers(&straight), log_numbers(&resumed));
    assert_eq!(summary_conditions(&straight), summary_conditions(&resumed));

    // The network runs the test set and its own conditions.
    let net = straight.join("network.json");
    let out = run_ok(
        pilqr()
            .args([
                "eval",
                "--task",
                "reacher",
                "--test-set",
                "--episodes",
                "4",
                "--policy",
            ])
            .arg(&net),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("the network policy (mean action)"),
        "{stdout}"
    );
    assert!(stdout.contains("| test set"), "{stdout}");
    let out = run_ok(
        pilqr()
            .args(["eval", "--task", "reacher", "--condition", "0,3", "--noisy"])
            .args(["--episodes", "2", "--policy"])
            .arg(&net),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("sampled with its variance"), "{stdout}");
    // The local controllers of the run still evaluate as before.
    run_ok(
        pilqr()
            .args(["eval", "--task", "reacher", "--episodes", "2", "--policy"])
            .arg(straight.join("policy.json")),
    );
}

#[test]
fn mdgps_on_policy_sampling_resumes_bit_identically() {
    let dir = temp_dir("mdgps-on-policy");
    let cfg = tiny_config(&dir, true);
    let straight = dir.join("straight");
    train(&cfg, &straight, 3, 2);
    let resumed = dir.join("resumed");
    train(&cfg, &resumed, 1, 2);
    run_ok(
        pilqr()
            .args(["train", "--resume", "--iterations", "3", "--quiet", "--out"])
            .arg(&resumed),
    );
    assert!(text(&straight.join("network.json")) == text(&resumed.join("network.json")));
    assert_eq!(log_numbers(&straight), log_numbers(&resumed));
    // Off-policy runs differ from iteration 1 on: the samples came from the network.
    let off = dir.join("off");
    train(&tiny_config(&dir, false), &off, 3, 2);
    let (a, b) = (log_numbers(&straight), log_numbers(&off));
    assert_eq!(
        a[..3],
        b[..3],
        "iteration 0 samples the local controllers in both"
    );
    assert_ne!(a[3..], b[3..]);
}

/// MDGPS-PILQR (the `[pilqr]` C-step) and MDGPS-PI² (the `[pi2]` one): each trains, resumes
/// bit-identically and differs from MDGPS-LQR-FLM.
#[test]
fn mdgps_pilqr_and_mdgps_pi2_train_and_resume() {
    for algo in ["mdgps-pilqr", "mdgps-pi2"] {
        mdgps_variant_trains_and_resumes(algo);
    }
}

fn mdgps_variant_trains_and_resumes(algo: &str) {
    let dir = temp_dir(algo);
    let cfg = tiny_config_of(&dir, algo, false);
    let straight = dir.join("straight");
    train(&cfg, &straight, 3, 2);
    let resumed = dir.join("resumed");
    train(&cfg, &resumed, 2, 1);
    run_ok(
        pilqr()
            .args(["train", "--resume", "--iterations", "3", "--quiet", "--out"])
            .arg(&resumed),
    );
    for f in ["network.json", "policy.json", "network-test.csv"] {
        assert!(
            text(&straight.join(f)) == text(&resumed.join(f)),
            "{f} differs"
        );
    }
    assert_eq!(log_numbers(&straight), log_numbers(&resumed));
    let config = text(&straight.join("config.toml"));
    assert!(config.contains(&format!("algo = \"{algo}\"")), "{config}");
    let lqr = dir.join("lqr");
    train(&tiny_config(&dir, false), &lqr, 3, 2);
    assert!(text(&straight.join("network.json")) != text(&lqr.join("network.json")));
}

#[test]
fn mdgps_user_errors() {
    let dir = temp_dir("mdgps-errors");
    for (name, text, needle) in [
        // An [mdgps] table in a config of another algorithm.
        (
            "bad",
            "task = \"reacher\"\nalgo = \"pilqr\"\n[mdgps]\nhidden = [4]\n",
            "[mdgps] table",
        ),
        // A test set for a task without one.
        (
            "pusher",
            "task = \"pusher\"\nalgo = \"mdgps-lqr-flm\"\n[mdgps]\ntest_episodes = 5\n",
            "only the reacher has a test set",
        ),
        // Settings out of their domain.
        (
            "zero",
            "task = \"reacher\"\nalgo = \"mdgps-lqr-flm\"\n[mdgps]\nhidden = [0]\n",
            "hidden layer widths",
        ),
    ] {
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        run_err(
            pilqr()
                .args(["train", "--quiet", "--config"])
                .arg(&path)
                .arg("--out")
                .arg(dir.join(format!("{name}-run"))),
            needle,
        );
    }
    // A network that does not fit the task.
    let out = dir.join("run");
    train(&tiny_config(&dir, false), &out, 1, 1);
    run_err(
        pilqr()
            .args(["eval", "--task", "pusher", "--policy"])
            .arg(out.join("network.json")),
        "the network maps 16 observations to 2 actions",
    );
}
