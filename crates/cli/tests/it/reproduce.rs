//! `pilqr reproduce` (`make reproduce QUICK=1`) end to end on a test-sized budget: the results
//! file, its figures and configurations, provenance, and resumption.

use std::path::Path;

use crate::common::{json, pilqr, run_ok, temp_dir};

/// `pilqr reproduce --quick` on the reacher and the door, `iterations` iterations, 2 samples.
fn reproduce(runs: &Path, iterations: usize) {
    run_ok(pilqr().args([
        "reproduce",
        "--quick",
        "--tasks",
        "reacher,door",
        "--iterations",
        &iterations.to_string(),
        "--samples",
        "2",
        "--quiet",
        "--runs",
        runs.to_str().unwrap(),
    ]));
}

/// The per-seed final metric `RESULTS.md` must show for a run: the mean over conditions of
/// `summary.json`'s final metrics.
fn summary_mean(dir: &Path) -> f64 {
    let s = json(&dir.join("summary.json"));
    let c = s["conditions"].as_array().unwrap();
    c.iter()
        .map(|c| c["final_metric"].as_f64().unwrap())
        .sum::<f64>()
        / c.len() as f64
}

/// The table row of `algo` in the section `### TASK on ode`.
fn row<'a>(md: &'a str, task: &str, algo: &str) -> &'a str {
    let section = md
        .split(&format!("### {task} on ode"))
        .nth(1)
        .unwrap_or_else(|| panic!("no {task} section:\n{md}"));
    section
        .lines()
        .find(|l| l.starts_with(&format!("| {algo} ")))
        .unwrap_or_else(|| panic!("no {algo} row for {task}:\n{md}"))
}

fn stints(dir: &Path) -> Vec<(u64, u64)> {
    json(&dir.join("provenance.json"))
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["from_iteration"].as_u64().unwrap(),
                s["to_iteration"].as_u64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn a_quick_reproduction_writes_results_and_resumes() {
    let runs = temp_dir("reproduce");
    reproduce(&runs, 1);
    let md = std::fs::read_to_string(runs.join("RESULTS.md")).unwrap();
    assert!(md.contains("**QUICK budget**"), "{md}");
    assert!(md.contains("logical cores"), "no CPU line:\n{md}");
    // Every algorithm of each task ran on seed 0, and its row shows its summary's numbers.
    for (task, algos) in [
        (
            "reacher",
            &[
                "pilqr",
                "lqr-flm",
                "pi2",
                "mdgps-lqr-flm",
                "mdgps-pilqr",
                "mdgps-pi2",
            ][..],
        ),
        ("door", &["pilqr", "lqr-flm", "pi2"][..]),
    ] {
        for algo in algos {
            let dir = runs.join(format!("{task}-ode/{algo}-seed0"));
            let mean = summary_mean(&dir);
            let r = row(&md, task, algo);
            assert!(r.contains(&format!("{mean:.4}")), "{r} lacks {mean:.4}");
            assert_eq!(stints(&dir), vec![(0, 1)], "{}", dir.display());
        }
        let svg = std::fs::read_to_string(runs.join(format!("results/{task}-ode.svg"))).unwrap();
        assert!(svg.contains("<svg"), "not an SVG");
        let toml = std::fs::read_to_string(runs.join(format!("results/{task}.toml"))).unwrap();
        assert!(toml.contains(&format!("[{task}]")), "{toml}");
    }
    // The door's four conditions get a table of their own: each condition's metric and whether
    // the seed solved it.
    let door = md.split("### door on ode").nth(1).unwrap();
    let per_condition = door
        .lines()
        .skip_while(|l| !l.starts_with("| per condition"))
        .find(|l| l.starts_with("| pilqr "))
        .unwrap_or_else(|| panic!("no per-condition row:\n{door}"));
    let s = json(&runs.join("door-ode/pilqr-seed0/summary.json"));
    for c in s["conditions"].as_array().unwrap() {
        let m = c["final_metric"].as_f64().unwrap();
        let solved = usize::from(c["solved"].as_bool().unwrap());
        let cell = format!("{m:.3} ± 0.000 ({solved}/1)");
        assert!(
            per_condition.contains(&cell),
            "{per_condition} lacks {cell}"
        );
    }
    let mdgps = std::fs::read_to_string(runs.join("results/reacher-mdgps.toml")).unwrap();
    assert!(mdgps.contains("[mdgps]"), "{mdgps}");
    // The MDGPS rows carry the network's test metric; every claim of both tasks has a verdict.
    assert!(row(&md, "reacher", "mdgps-pilqr").contains("(network "));
    let claims = md
        .lines()
        .filter(|l| {
            l.split('|')
                .any(|cell| matches!(cell.trim(), "agrees" | "**differs**"))
        })
        .count();
    assert_eq!(claims, 3 + 3, "{md}");

    // A longer budget continues every run from its checkpoint; the same budget again trains
    // nothing.
    reproduce(&runs, 2);
    let dir = runs.join("door-ode/pilqr-seed0");
    assert_eq!(stints(&dir), vec![(0, 1), (1, 2)]);
    let before = std::fs::read(dir.join("checkpoint.json")).unwrap();
    reproduce(&runs, 2);
    assert_eq!(stints(&dir), vec![(0, 1), (1, 2)]);
    assert_eq!(std::fs::read(dir.join("checkpoint.json")).unwrap(), before);
    let md = std::fs::read_to_string(runs.join("RESULTS.md")).unwrap();
    let mean = summary_mean(&dir);
    assert!(row(&md, "door", "pilqr").contains(&format!("{mean:.4}")));

    // --report-only trains nothing: a deleted run stays missing and is counted as such.
    std::fs::remove_dir_all(runs.join("door-ode/pi2-seed0")).unwrap();
    run_ok(pilqr().args([
        "reproduce",
        "--quick",
        "--tasks",
        "reacher,door",
        "--iterations",
        "2",
        "--samples",
        "2",
        "--quiet",
        "--report-only",
        "--runs",
        runs.to_str().unwrap(),
    ]));
    assert!(!runs.join("door-ode/pi2-seed0").exists());
    let md = std::fs::read_to_string(runs.join("RESULTS.md")).unwrap();
    assert!(md.contains("**1 of 3 runs not finished yet**"), "{md}");
    assert!(md.contains("(so far: 2 of 3 runs"), "{md}");
    assert!(!md
        .split("### door on ode")
        .nth(1)
        .unwrap()
        .contains("| pi2 "));
}

/// A run whose method fails part-way (here PI² with a single sample per iteration) does not end
/// the comparison: its last controllers are evaluated, the table names the failure, and the
/// next invocation reuses it instead of failing again.
#[test]
fn a_run_that_fails_is_reported_and_not_retried() {
    let out = temp_dir("compare-failure");
    let compare = || {
        run_ok(
            pilqr()
                .args(["compare", "--task", "reacher", "--algos", "pi2,lqr-flm"])
                .args(["--seeds", "1", "--iterations", "2", "--samples", "1"])
                .args(["--condition", "0", "--quiet", "--out"])
                .arg(&out),
        )
    };
    compare();
    let dir = out.join("pi2-seed0");
    let failure = json(&dir.join("failure.json"));
    assert_eq!(failure["iteration"], 0);
    let error = failure["error"].as_str().unwrap();
    assert!(error.contains("at least 2 samples"), "{error}");
    // The message names each cause once.
    assert_eq!(error.matches("at least 2 samples").count(), 1, "{error}");
    let summary = json(&dir.join("summary.json"));
    assert_eq!(summary["iterations"], 0);
    let table = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(
        table.contains("pi2 seed 0: stopped at iteration 0"),
        "{table}"
    );
    // LQR-FLM's run (its dynamics fit needs 2 samples too) was tried after PI²'s failed.
    let lqr = json(&out.join("lqr-flm-seed0/failure.json"));
    assert!(
        lqr["error"].as_str().unwrap().contains("dynamics fit"),
        "{lqr}"
    );
    assert!(table.contains("lqr-flm seed 0: stopped at iteration 0"));
    compare();
    assert_eq!(stints(&dir), vec![(0, 0)], "the failed run was retried");
}

/// `--report-only` before any run has finished still writes the file, every task "not run yet".
#[test]
fn a_report_before_any_run_names_every_task_as_not_run() {
    let runs = temp_dir("reproduce-empty");
    run_ok(
        pilqr()
            .args(["reproduce", "--quick", "--report-only", "--quiet", "--runs"])
            .arg(&runs),
    );
    let md = std::fs::read_to_string(runs.join("RESULTS.md")).unwrap();
    for task in ["reacher", "pusher", "door", "plug", "hockey"] {
        let section = md
            .split(&format!("## {task}\n"))
            .nth(1)
            .unwrap_or_else(|| panic!("no {task} section:\n{md}"));
        assert!(section.trim_start().starts_with("Not run yet."), "{md}");
    }
    assert!(std::fs::read_dir(&runs).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .contains("-ode")));
}
