//! The `pilqr` binary end to end on tiny budgets: train, resume (also after a kill in the
//! middle of a run) with bit-identical numbers, the default config round trip, rollout of
//! actions and policies, eval, compare, and every user error ending in one `error:` line and a
//! non-zero exit, never a panic.

use std::path::Path;
use std::process::{Command, Stdio};

use crate::common::*;
use std::time::{Duration, Instant};

fn tiny_train(out: &Path, iterations: usize) -> Command {
    let mut c = pilqr();
    c.args([
        "train",
        "--task",
        "pusher",
        "--algo",
        "pilqr",
        "--condition",
        "0",
        "--samples",
        "6",
    ])
    .args([
        "--iterations",
        &iterations.to_string(),
        "--seed",
        "3",
        "--quiet",
        "--out",
    ])
    .arg(out);
    c
}

#[test]
fn train_writes_every_output_and_resume_is_bit_identical() {
    let dir = temp_dir("train");
    let straight = dir.join("straight");
    run_ok(&mut tiny_train(&straight, 3));
    for f in [
        "config.toml",
        "log.csv",
        "curve.svg",
        "curve.png",
        "summary.json",
        "policy.json",
        "policy-001.json",
        "policy-003.json",
        "checkpoint.json",
    ] {
        assert!(straight.join(f).exists(), "missing {f}");
    }
    let leftovers: Vec<_> = std::fs::read_dir(&straight)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    let summary = json(&straight.join("summary.json"));
    assert_eq!(summary["episodes_per_condition"], 18);
    assert!(summary["conditions"][0]["final_metric"].as_f64().unwrap() > 0.0);
    assert_eq!(log_numbers(&straight).len(), 4, "header + 3 rows");
    // Two iterations, then resume to three: the same numbers.
    let resumed = dir.join("resumed");
    run_ok(&mut tiny_train(&resumed, 2));
    run_ok(
        pilqr()
            .args(["train", "--resume", "--iterations", "3", "--quiet", "--out"])
            .arg(&resumed),
    );
    assert_eq!(
        json(&straight.join("policy.json")),
        json(&resumed.join("policy.json"))
    );
    assert_eq!(log_numbers(&straight), log_numbers(&resumed));
    assert_eq!(
        json(&straight.join("summary.json"))["conditions"],
        json(&resumed.join("summary.json"))["conditions"]
    );
    // The resolved config reproduces the run.
    let again = dir.join("again");
    run_ok(
        pilqr()
            .args(["train", "--quiet", "--config"])
            .arg(straight.join("config.toml"))
            .arg("--out")
            .arg(&again),
    );
    assert_eq!(
        json(&straight.join("policy.json")),
        json(&again.join("policy.json"))
    );
    // A folder holding a run is not overwritten.
    run_err(&mut tiny_train(&straight, 3), "already holds a run");
}

#[test]
fn a_run_killed_mid_iteration_resumes_to_the_same_numbers() {
    let dir = temp_dir("kill");
    let straight = dir.join("straight");
    run_ok(&mut tiny_train(&straight, 5));
    assert!(straight.join("policy-005.json").exists());
    let killed = dir.join("killed");
    let mut child = tiny_train(&killed, 5)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    // Kill it once the first iteration is under way (the checkpoint of iteration 0 exists).
    while !killed.join("policy-001.json").exists() && start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(5));
    }
    // Still running when killed: no exit status yet, the status afterwards is the kill's, and
    // the last iteration's policies were never written.
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended before it could be killed"
    );
    child.kill().unwrap();
    let status = child.wait().unwrap();
    {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(status.signal(), Some(9), "not killed: {status}");
    }
    assert!(killed.join("policy-001.json").exists());
    assert!(
        !killed.join("policy-005.json").exists(),
        "the killed run finished"
    );
    run_ok(
        pilqr()
            .args(["train", "--resume", "--quiet", "--out"])
            .arg(&killed),
    );
    assert_eq!(
        json(&straight.join("policy.json")),
        json(&killed.join("policy.json"))
    );
    assert_eq!(log_numbers(&straight), log_numbers(&killed));
}

#[test]
fn the_printed_default_config_parses_back_and_unknown_keys_are_errors() {
    let dir = temp_dir("config");
    for (task, algo) in [
        ("pusher", "pilqr"),
        ("reacher", "lqr-flm"),
        ("pusher", "pi2"),
    ] {
        let out = run_ok(pilqr().args(["config", "--task", task, "--algo", algo]));
        let text = String::from_utf8(out.stdout).unwrap();
        assert!(text.contains("# ") && text.contains(&format!("task = \"{task}\"")));
        let path = dir.join(format!("{task}-{algo}.toml"));
        std::fs::write(&path, &text).unwrap();
        // Training from it with one tiny iteration works.
        run_ok(
            pilqr()
                .args([
                    "train",
                    "--quiet",
                    "--iterations",
                    "1",
                    "--samples",
                    "2",
                    "--condition",
                    "0",
                    "--config",
                ])
                .arg(&path)
                .arg("--out")
                .arg(dir.join(format!("run-{task}-{algo}"))),
        );
    }
    let bad = dir.join("bad.toml");
    for (text, needle) in [
        (
            "task = \"pusher\"\nalgo = \"pilqr\"\nsampels = 3\n",
            "sampels",
        ),
        (
            "task = \"pusher\"\nalgo = \"pilqr\"\n[pilqr]\nratio_dec = \"high\"\n",
            "pilqr.ratio_dec",
        ),
        (
            "task = \"pusher\"\nalgo = \"pilqr\"\n[reacher]\nsubsteps = 4\n",
            "[reacher]",
        ),
        ("task = \"juggling\"\n", "unknown task `juggling`"),
        ("task = [1\n", "malformed TOML"),
    ] {
        std::fs::write(&bad, text).unwrap();
        run_err(
            pilqr()
                .args(["train", "--config"])
                .arg(&bad)
                .arg("--out")
                .arg(dir.join("x")),
            needle,
        );
    }
    run_err(
        pilqr()
            .args(["train", "--task", "reacher", "--config"])
            .arg(dir.join("pusher-pilqr.toml"))
            .arg("--out")
            .arg(dir.join("x")),
        "is a config for task Pusher but --task is Reacher",
    );
    run_err(
        pilqr()
            .args(["train", "--config"])
            .arg(dir.join("missing.toml"))
            .arg("--out")
            .arg(dir.join("x")),
        "missing.toml",
    );
}

#[test]
fn train_rollout_and_eval_run_on_bullet_and_do_not_depend_on_threads() {
    let dir = temp_dir("bullet");
    let (one, two, ode) = (dir.join("one"), dir.join("two"), dir.join("ode"));
    run_ok(tiny_train(&one, 2).args(["--backend", "bullet", "--threads", "1"]));
    run_ok(tiny_train(&two, 2).args(["--backend", "bullet", "--threads", "2"]));
    run_ok(&mut tiny_train(&ode, 2));
    assert_eq!(log_numbers(&one), log_numbers(&two));
    assert_eq!(
        json(&one.join("policy.json")),
        json(&two.join("policy.json"))
    );
    // Another engine, other numbers: the switch reaches the simulation.
    assert_ne!(log_numbers(&one), log_numbers(&ode));
    let eval = run_ok(
        pilqr()
            .args([
                "eval",
                "--task",
                "pusher",
                "--backend",
                "bullet",
                "--episodes",
                "2",
                "--policy",
            ])
            .arg(one.join("policy.json")),
    );
    assert!(String::from_utf8_lossy(&eval.stdout).contains("success rate"));
    let states = dir.join("states.json");
    run_ok(
        pilqr()
            .args([
                "rollout",
                "--task",
                "pusher",
                "--backend",
                "bullet",
                "--policy",
            ])
            .arg(one.join("policy.json"))
            .arg("--out")
            .arg(&states),
    );
    assert!(json(&states)["X"].as_array().is_some_and(|x| !x.is_empty()));
    // The reacher too.
    run_ok(
        pilqr()
            .args([
                "train",
                "--task",
                "reacher",
                "--backend",
                "bullet",
                "--condition",
                "0",
            ])
            .args(["--iterations", "1", "--samples", "2", "--quiet", "--out"])
            .arg(dir.join("reacher")),
    );
}

#[test]
fn compare_backends_reports_both_engines_against_mujoco_and_each_other() {
    let dir = temp_dir("compare-backends");
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tasks/tests/data/mujoco");
    let out = run_ok(
        pilqr()
            .args([
                "compare-backends",
                "--task",
                "pusher",
                "--condition",
                "1",
                "--repeats",
                "1",
            ])
            .arg("--mujoco")
            .arg(data.join("pusher-1.json"))
            .arg("--out")
            .arg(&dir),
    );
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let md = std::fs::read_to_string(dir.join("compare-backends.md")).unwrap();
    assert!(text.contains(&md), "the report printed is the one written");
    for needle in [
        "| ode ",
        "| bullet ",
        "free (MuJoCo",
        "push (MuJoCo",
        "block ",
    ] {
        assert!(md.contains(needle), "report lacks `{needle}`:\n{md}");
    }
    assert!(dir.join("compare-backends.svg").exists());
    // The policy mode: the initial controller with seeded noise, ODE the reference.
    let out = run_ok(pilqr().args([
        "compare-backends",
        "--task",
        "reacher",
        "--seed",
        "2",
        "--repeats",
        "1",
    ]));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("largest joint difference from ode") && text.contains("| bullet "),
        "{text}"
    );
    // A reference of another condition is refused.
    run_err(
        pilqr()
            .args(["compare-backends", "--task", "pusher", "--mujoco"])
            .arg(data.join("pusher-1.json")),
        "condition 1",
    );
}

/// Trains `task` briefly on both engines with `args` and checks what every task's run carries:
/// the metric's meaning and threshold in `summary.json`, the task's table in the resolved
/// `config.toml`; then a config of `other` with this task's table is refused. Returns each
/// engine's summary.
fn trains_on_both_engines(
    task: &str,
    args: &[&str],
    metric: &str,
    success_below: f64,
    other: &str,
) -> Vec<serde_json::Value> {
    let dir = temp_dir(task);
    let mut summaries = Vec::new();
    for backend in ["ode", "bullet"] {
        let out = dir.join(backend);
        run_ok(
            pilqr()
                .args(["train", "--task", task, "--backend", backend, "--quiet"])
                .args(args)
                .arg("--out")
                .arg(&out),
        );
        let summary = json(&out.join("summary.json"));
        assert_eq!(summary["metric"], metric, "{task} on {backend}");
        assert_eq!(summary["success_below"], success_below);
        let config = std::fs::read_to_string(out.join("config.toml")).unwrap();
        assert!(config.contains(&format!("[{task}]")), "{config}");
        summaries.push(summary);
    }
    let path = dir.join("mixed.toml");
    std::fs::write(
        &path,
        format!("task = \"{other}\"\nalgo = \"pilqr\"\n[{task}]\nsubsteps = 5\n"),
    )
    .unwrap();
    run_err(
        pilqr()
            .args(["train", "--config"])
            .arg(&path)
            .arg("--out")
            .arg(dir.join("mixed")),
        &format!("[{task}]"),
    );
    summaries
}

/// The first condition's final metric of a summary.
fn first_metric(summary: &serde_json::Value) -> f64 {
    summary["conditions"][0]["final_metric"].as_f64().unwrap()
}

#[test]
fn the_door_trains_on_both_engines_with_its_own_metric() {
    let summaries = trains_on_both_engines(
        "door",
        &["--condition", "0", "--iterations", "1", "--samples", "2"],
        "minimum hinge angle over the episode, rad",
        -0.5,
        "pusher",
    );
    for s in &summaries {
        // The initial controller barely moves the door: its minimum angle is near 0, not opened.
        let m = first_metric(s);
        assert!(m <= 1e-9 && m > -0.5, "{m}");
    }
}

/// The task's defaults in `pilqr config`: 25 iterations of 10 samples and its table.
fn real_robot_defaults(task: &str, table_line: &str) {
    let out = run_ok(pilqr().args(["config", "--task", task, "--algo", "pilqr"]));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("iterations = 25") && text.contains("samples = 10"),
        "{text}"
    );
    assert!(
        text.contains(&format!("[{task}]")) && text.contains(table_line),
        "{text}"
    );
}

#[test]
fn the_plug_trains_on_both_engines_with_its_prong_metric() {
    real_robot_defaults("plug", "conditions = \"single\"");
    let summaries = trains_on_both_engines(
        "plug",
        &["--iterations", "2", "--samples", "3"],
        "largest final prong-tip distance from its target, m",
        0.005,
        "door",
    );
    for s in &summaries {
        assert_eq!(s["conditions"].as_array().unwrap().len(), 1);
        // Two short iterations do not bring the plug half a metre to the socket.
        let m = first_metric(s);
        assert!(m.is_finite() && m > 0.005, "{m}");
    }
}

#[test]
fn hockey_trains_on_both_engines_with_its_goal_metric() {
    real_robot_defaults("hockey", "goal_offsets = [0.0]");
    let summaries = trains_on_both_engines(
        "hockey",
        &["--iterations", "1", "--samples", "2"],
        "signed distance of the final puck centre from the goal interior, m",
        0.0,
        "plug",
    );
    for s in &summaries {
        assert_eq!(s["conditions"].as_array().unwrap().len(), 1);
        // The initial controller starts with the stick turned away: the puck stays where it
        // was, outside the goal 1.4 m away.
        let m = first_metric(s);
        assert!(m > 1.0, "{m}");
    }
}

#[test]
fn user_errors_end_with_one_clear_message() {
    let dir = temp_dir("errors");
    // clap's own errors (unknown task or algorithm) exit non-zero with usage, never a panic.
    let out = pilqr()
        .args(["train", "--task", "juggling", "--out"])
        .arg(dir.join("x"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("invalid value 'juggling'"));
    run_err(
        pilqr().args(["train", "--out"]).arg(dir.join("x")),
        "--task",
    );
    run_err(
        pilqr()
            .args(["train", "--task", "pusher", "--condition", "7", "--out"])
            .arg(dir.join("x")),
        "condition",
    );
    run_err(
        pilqr()
            .args(["train", "--resume", "--out"])
            .arg(dir.join("nothing")),
        "checkpoint.json",
    );
    run_err(
        pilqr()
            .args(["eval", "--task", "pusher", "--policy"])
            .arg(dir.join("nope.json")),
        "nope.json",
    );
    std::fs::write(dir.join("garbage.json"), "{\"K\": [").unwrap();
    run_err(
        pilqr()
            .args(["eval", "--task", "pusher", "--policy"])
            .arg(dir.join("garbage.json")),
        "garbage.json",
    );
    std::fs::write(dir.join("actions.json"), "{\"U\": [[0.0, 1.0]]}").unwrap();
    run_err(
        pilqr()
            .args(["rollout", "--task", "pusher", "--actions"])
            .arg(dir.join("actions.json"))
            .arg("--out")
            .arg(dir.join("s.json")),
        "T = 100",
    );
}

#[test]
fn rollout_replays_actions_and_policies_and_eval_reports_the_metric() {
    let dir = temp_dir("rollout");
    // Zero actions from condition 1: the pusher stays at its initial state.
    let zeros: Vec<Vec<f64>> = vec![vec![0.0; 4]; 100];
    std::fs::write(
        dir.join("zero.json"),
        serde_json::json!({ "U": zeros }).to_string(),
    )
    .unwrap();
    run_ok(
        pilqr()
            .args([
                "rollout",
                "--task",
                "pusher",
                "--condition",
                "1",
                "--actions",
            ])
            .arg(dir.join("zero.json"))
            .arg("--out")
            .arg(dir.join("states.json")),
    );
    let s = json(&dir.join("states.json"));
    let x = s["X"].as_array().unwrap();
    assert_eq!(x.len(), 100);
    assert_eq!(x[0].as_array().unwrap().len(), 36);
    assert_eq!(x[0], x[99], "zero torque keeps the pusher at rest");
    assert!(
        (x[0][18].as_f64().unwrap() - 1.025).abs() < 1e-12,
        "block site x of condition 1"
    );
    // Saturating actions are reported clamped.
    let big: Vec<Vec<f64>> = vec![vec![5.0, -5.0, 0.0, 0.0]; 100];
    std::fs::write(
        dir.join("big.json"),
        serde_json::json!({ "U": big }).to_string(),
    )
    .unwrap();
    run_ok(
        pilqr()
            .args(["rollout", "--task", "pusher", "--actions"])
            .arg(dir.join("big.json"))
            .arg("--out")
            .arg(dir.join("big-states.json")),
    );
    assert_eq!(
        json(&dir.join("big-states.json"))["U_applied"][0],
        serde_json::json!([2.0, -2.0, 0.0, 0.0])
    );
    // Train a policy, roll it out (mean and seeded), evaluate it.
    let run = dir.join("run");
    run_ok(&mut tiny_train(&run, 1));
    for extra in [vec![], vec!["--seed", "4"]] {
        run_ok(
            pilqr()
                .args([
                    "rollout",
                    "--task",
                    "pusher",
                    "--condition",
                    "0",
                    "--policy",
                ])
                .arg(run.join("policy.json"))
                .args(&extra)
                .arg("--out")
                .arg(dir.join("policy-states.json")),
        );
    }
    let out = run_ok(
        pilqr()
            .args(["eval", "--task", "pusher", "--episodes", "4", "--policy"])
            .arg(run.join("policy.json")),
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("success rate") && text.contains("| 0 "),
        "{text}"
    );
    // The reacher's test set, each episode with the nearest training condition's controller.
    let reach = dir.join("reach");
    run_ok(
        pilqr()
            .args([
                "train",
                "--task",
                "reacher",
                "--algo",
                "pi2",
                "--condition",
                "0,5",
                "--iterations",
                "1",
                "--samples",
                "2",
                "--quiet",
                "--out",
            ])
            .arg(&reach),
    );
    let out = run_ok(
        pilqr()
            .args([
                "eval",
                "--task",
                "reacher",
                "--test-set",
                "--episodes",
                "6",
                "--policy",
            ])
            .arg(reach.join("policy.json")),
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("6 test episodes (seed 300)") && text.contains("| test set"),
        "{text}"
    );
    run_err(
        pilqr()
            .args(["eval", "--task", "pusher", "--test-set", "--policy"])
            .arg(run.join("policy.json")),
        "reacher only",
    );
    // A policy trained on condition 0 cannot be evaluated on condition 2.
    run_err(
        pilqr()
            .args(["eval", "--task", "pusher", "--condition", "2", "--policy"])
            .arg(run.join("policy.json")),
        "condition 2",
    );
}

#[test]
fn compare_writes_a_plot_and_a_table_and_continues_where_it_stopped() {
    let dir = temp_dir("compare");
    let cmd = || {
        let mut c = pilqr();
        c.args([
            "compare",
            "--task",
            "pusher",
            "--algos",
            "pilqr,pi2",
            "--seeds",
            "2",
            "--iterations",
            "1",
            "--samples",
            "3",
            "--quiet",
            "--out",
        ])
        .arg(&dir);
        c
    };
    let out = run_ok(&mut cmd());
    let table = std::fs::read_to_string(dir.join("table.md")).unwrap();
    assert!(
        table.contains("| pilqr") && table.contains("| pi2"),
        "{table}"
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("table.md"));
    for f in [
        "curve.svg",
        "curve.png",
        "pilqr-seed0/summary.json",
        "pi2-seed1/summary.json",
    ] {
        assert!(dir.join(f).exists(), "missing {f}");
    }
    // A second call reuses the finished runs and writes the same table.
    run_ok(&mut cmd());
    assert_eq!(
        std::fs::read_to_string(dir.join("table.md"))
            .unwrap()
            .lines()
            .filter(|l| l.starts_with("| p"))
            .map(|l| l
                .rsplit_once('|')
                .unwrap()
                .0
                .rsplit_once('|')
                .unwrap()
                .0
                .to_owned())
            .collect::<Vec<_>>(),
        table
            .lines()
            .filter(|l| l.starts_with("| p"))
            .map(|l| l
                .rsplit_once('|')
                .unwrap()
                .0
                .rsplit_once('|')
                .unwrap()
                .0
                .to_owned())
            .collect::<Vec<_>>()
    );
}
