//! `pilqr update` on the toy example in `examples-data/offline/` (a 1-D point mass, T = 4,
//! dX = 2, dU = 1, N = 8; see `generate.py` there): every algorithm, the state carried across
//! calls, the refusal of a stale controller, and the input errors. Every file the program writes
//! goes to a fresh folder under the system temp dir; the source tree is only read.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

use lingauss::{LinGaussPolicy, PolicyJson, SamplesJson};
use serde_json::{json, Value};

/// The toy system of `generate.py`: `p' = p + DT v`, `v' = v + DT u`; cost
/// `½ (p² + Q_V v²) + ½ R u²` per step.
const DT: f64 = 0.1;
const Q_V: f64 = 0.1;
const R: f64 = 0.01;

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("examples-data/offline")
        .join(name)
}

/// A fresh folder under the temp dir, removed when dropped.
struct Scratch(PathBuf);

impl Scratch {
    fn new(tag: &str) -> Self {
        static COUNT: AtomicUsize = AtomicUsize::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let dir = std::env::temp_dir().join(format!(
            "pilqr-offline-{tag}-{}-{nanos}-{}",
            std::process::id(),
            COUNT.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }

    fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    fn write(&self, name: &str, text: &str) -> PathBuf {
        let path = self.path(name);
        std::fs::write(&path, text).unwrap();
        path
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The files of one `pilqr update` call.
struct Call<'a> {
    algo: &'a str,
    samples: PathBuf,
    policy: PathBuf,
    cost: Option<PathBuf>,
    state: PathBuf,
    out: PathBuf,
    config: Option<PathBuf>,
    extra: &'a [&'a str],
}

impl<'a> Call<'a> {
    /// The committed example, writing state and output into `dir`.
    fn example(algo: &'a str, dir: &Scratch) -> Self {
        Self {
            algo,
            samples: example("samples.json"),
            policy: example("policy.json"),
            cost: Some(example("cost.json")),
            state: dir.path("state.json"),
            out: dir.path("policy1.json"),
            config: Some(example("run.toml")),
            extra: &[],
        }
    }

    fn run(&self) -> Output {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_pilqr"));
        cmd.arg("update")
            .args(["--algo", self.algo])
            .arg("--samples")
            .arg(&self.samples)
            .arg("--policy")
            .arg(&self.policy)
            .arg("--state")
            .arg(&self.state)
            .arg("--out")
            .arg(&self.out);
        if let Some(c) = &self.cost {
            cmd.arg("--cost-derivatives").arg(c);
        }
        if let Some(c) = &self.config {
            cmd.arg("--config").arg(c);
        }
        cmd.args(self.extra);
        cmd.env("RUST_BACKTRACE", "1").output().unwrap()
    }
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_ok(o: &Output) {
    assert!(
        o.status.success(),
        "pilqr update failed: {}\n{}",
        o.status,
        stderr(o)
    );
}

/// A failure reported as one `error:` line, without a panic or a backtrace; returns the line.
fn assert_clean_error(o: &Output) -> String {
    let err = stderr(o);
    assert!(
        !o.status.success(),
        "expected a failure, got success: {}",
        stdout(o)
    );
    assert!(
        !err.contains("panicked") && !err.to_lowercase().contains("backtrace"),
        "{err}"
    );
    let lines: Vec<&str> = err.trim_end().lines().collect();
    assert_eq!(lines.len(), 1, "expected one line: {err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    lines[0].to_owned()
}

fn read_policy(path: &Path) -> LinGaussPolicy {
    let text = std::fs::read_to_string(path).unwrap();
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// `(K, k, Σ)` of a policy, flattened, for comparisons.
fn numbers(p: &LinGaussPolicy) -> Vec<f64> {
    let j = PolicyJson::from(p.clone());
    let flat = |v: &Vec<Vec<Vec<f64>>>| v.iter().flatten().flatten().copied().collect::<Vec<_>>();
    let mut out = flat(&j.K);
    out.extend(j.k.iter().flatten());
    out.extend(flat(&j.pol_covar));
    out
}

/// The example's samples re-run under `policy`: the same initial states, action noise and
/// process noise (recovered from the committed trajectories), so the batch is exactly what the
/// toy system gives with the new controller. Returns the samples and their cost derivatives.
fn resample(policy: &LinGaussPolicy) -> (Value, Value) {
    let base: SamplesJson =
        serde_json::from_str(&std::fs::read_to_string(example("samples.json")).unwrap()).unwrap();
    let noise = base.noise.as_ref().unwrap();
    let p = PolicyJson::from(policy.clone());
    let chol = p.chol_pol_covar.as_ref().unwrap();
    let (mut xs, mut us) = (Vec::new(), Vec::new());
    let mut cost = [(); 6].map(|()| Vec::new());
    for n in 0..base.X.len() {
        let (x_old, u_old) = (&base.X[n], &base.U[n]);
        let t_len = x_old.len();
        let mut x = x_old[0].clone();
        let (mut xn, mut un) = (Vec::new(), Vec::new());
        for t in 0..t_len {
            let u = p.K[t][0][0] * x[0]
                + p.K[t][0][1] * x[1]
                + p.k[t][0]
                + chol[t][0][0] * noise[n][t][0];
            xn.push(x.clone());
            un.push(vec![u]);
            if t + 1 < t_len {
                let w = [
                    x_old[t + 1][0] - (x_old[t][0] + DT * x_old[t][1]),
                    x_old[t + 1][1] - (x_old[t][1] + DT * u_old[t][0]),
                ];
                x = vec![x[0] + DT * x[1] + w[0], x[1] + DT * u + w[1]];
            }
        }
        let c: [Value; 6] = [
            json!(xn
                .iter()
                .zip(&un)
                .map(|(x, u)| 0.5 * (x[0] * x[0] + Q_V * x[1] * x[1]) + 0.5 * R * u[0] * u[0])
                .collect::<Vec<_>>()),
            json!(xn.iter().map(|x| [x[0], Q_V * x[1]]).collect::<Vec<_>>()),
            json!(un.iter().map(|u| [R * u[0]]).collect::<Vec<_>>()),
            json!(vec![[[1.0, 0.0], [0.0, Q_V]]; t_len]),
            json!(vec![[[R]]; t_len]),
            json!(vec![[[0.0, 0.0]]; t_len]),
        ];
        for (acc, v) in cost.iter_mut().zip(c) {
            acc.push(v);
        }
        xs.push(xn);
        us.push(un);
    }
    let [l, lx, lu, lxx, luu, lux] = cost;
    (
        json!({"X": xs, "U": us, "noise": noise}),
        json!({"l": l, "lx": lx, "lu": lu, "lxx": lxx, "luu": luu, "lux": lux}),
    )
}

/// One update of the committed example with `algo`, then a second from the new controller on
/// samples drawn with it, then a stale call (the first controller again), which is refused.
fn two_updates(algo: &str) {
    let dir = Scratch::new(algo);
    let first = Call::example(algo, &dir);
    let o = first.run();
    assert_ok(&o);
    assert!(
        stdout(&o).starts_with("iteration 0: sampled cost "),
        "{}",
        stdout(&o)
    );
    let old = read_policy(&first.policy);
    let new = read_policy(&first.out);
    assert_eq!((new.horizon(), new.dx(), new.du()), (4, 2, 1));
    assert_ne!(
        numbers(&new),
        numbers(&old),
        "{algo} left the policy unchanged"
    );
    let state = read_json(&first.state);
    assert_eq!(state["algo"], algo);
    assert_eq!(state["iteration"], 1);

    // The second call: new samples from the new controller, the same state file.
    let (samples, cost) = resample(&new);
    let second = Call {
        samples: dir.write("samples2.json", &samples.to_string()),
        cost: Some(dir.write("cost2.json", &cost.to_string())),
        policy: first.out.clone(),
        out: dir.path("policy2.json"),
        ..Call::example(algo, &dir)
    };
    let o = second.run();
    assert_ok(&o);
    assert!(stdout(&o).starts_with("iteration 1: "), "{}", stdout(&o));
    let newer = read_policy(&second.out);
    assert_eq!(newer.horizon(), 4);
    assert_ne!(numbers(&newer), numbers(&new));
    assert_eq!(read_json(&second.state)["iteration"], 2);

    // A stale controller: the state expects samples of policy2.json now.
    let before = std::fs::read(&second.state).unwrap();
    let stale = Call {
        out: dir.path("policy3.json"),
        ..second
    };
    let line = assert_clean_error(&stale.run());
    assert!(
        line.contains("policy1.json") && line.contains("state.json"),
        "{line}"
    );
    assert!(
        line.contains("sample with the policy written by the last update"),
        "{line}"
    );
    assert!(
        !stale.out.exists(),
        "a refused update wrote {}",
        stale.out.display()
    );
    assert_eq!(
        std::fs::read(&stale.state).unwrap(),
        before,
        "the state changed"
    );
}

#[test]
fn pilqr_updates_the_example_twice_and_refuses_a_stale_policy() {
    two_updates("pilqr");
}

#[test]
fn lqr_flm_updates_the_example_twice_and_refuses_a_stale_policy() {
    two_updates("lqr-flm");
}

#[test]
fn pi2_updates_the_example_twice_and_refuses_a_stale_policy() {
    two_updates("pi2");
}

#[test]
fn the_same_policy_and_samples_again_are_refused() {
    let dir = Scratch::new("again");
    let call = Call::example("pilqr", &dir);
    assert_ok(&call.run());
    let line = assert_clean_error(&call.run());
    assert!(line.contains("is not the controller"), "{line}");
}

#[test]
fn the_default_gmm_prior_also_works_without_a_config() {
    let dir = Scratch::new("gmm");
    let call = Call {
        config: None,
        ..Call::example("pilqr", &dir)
    };
    assert_ok(&call.run());
    let state = read_json(&call.state);
    assert!(
        state["dynamics"]["gmm_prior"].is_object(),
        "{}",
        state["dynamics"]
    );
    assert_eq!(read_policy(&call.out).horizon(), 4);
}

#[test]
fn the_flags_decide_the_algorithm_over_the_config_file() {
    let dir = Scratch::new("algo");
    let call = Call {
        config: Some(dir.write("run.toml", "algo = \"pi2\"\n[dynamics]\nmodel = \"lr\"\n")),
        ..Call::example("lqr-flm", &dir)
    };
    assert_ok(&call.run());
    assert_eq!(read_json(&call.state)["algo"], "lqr-flm");
}

#[test]
fn samples_of_the_wrong_state_dimension_are_rejected() {
    let dir = Scratch::new("dx");
    let mut samples = read_json(&example("samples.json"));
    for x in samples["X"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .flat_map(|s| s.as_array_mut().unwrap())
    {
        x.as_array_mut().unwrap().push(json!(0.0));
    }
    let call = Call {
        samples: dir.write("samples.json", &samples.to_string()),
        ..Call::example("pilqr", &dir)
    };
    let line = assert_clean_error(&call.run());
    assert!(line.contains("dX = 3") && line.contains("dX = 2"), "{line}");
    assert!(!call.state.exists() && !call.out.exists());
}

#[test]
fn a_missing_samples_file_is_named() {
    let dir = Scratch::new("missing");
    let call = Call {
        samples: dir.path("no-such-samples.json"),
        ..Call::example("pilqr", &dir)
    };
    let line = assert_clean_error(&call.run());
    assert!(
        line.contains("cannot read") && line.contains("no-such-samples.json"),
        "{line}"
    );
}

#[test]
fn malformed_json_is_reported_with_the_file() {
    let dir = Scratch::new("malformed");
    let broken = dir.write("broken.json", "{\"X\": [[[1.0, 2.0]],\n");
    for (samples, cost) in [
        (broken.clone(), Some(example("cost.json"))),
        (example("samples.json"), Some(broken.clone())),
    ] {
        let call = Call {
            samples,
            cost,
            ..Call::example("pilqr", &dir)
        };
        let line = assert_clean_error(&call.run());
        assert!(line.contains(&broken.display().to_string()), "{line}");
    }
}

#[test]
fn pi2_without_the_stored_noise_is_rejected() {
    let dir = Scratch::new("noise");
    let mut samples = read_json(&example("samples.json"));
    samples.as_object_mut().unwrap().remove("noise");
    let call = Call {
        samples: dir.write("samples.json", &samples.to_string()),
        ..Call::example("pi2", &dir)
    };
    let line = assert_clean_error(&call.run());
    assert!(line.contains("noise"), "{line}");
}

/// The committed files agree with the toy of `generate.py` (rounded to 6 decimals there): the
/// initial controller replayed on the stored noise gives back `samples.json` and `cost.json`.
#[test]
fn the_committed_example_is_consistent() {
    let (samples, cost) = resample(&read_policy(&example("policy.json")));
    fn flat(v: &Value) -> Vec<f64> {
        match v {
            Value::Array(a) => a.iter().flat_map(flat).collect(),
            v => vec![v.as_f64().unwrap()],
        }
    }
    let close = |a: &Value, b: &Value, what: &str| {
        let (a, b) = (flat(a), flat(b));
        assert_eq!(a.len(), b.len(), "{what}");
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            assert!((x - y).abs() < 2e-6, "{what}[{i}]: {x} vs {y}");
        }
    };
    let (s0, c0) = (
        read_json(&example("samples.json")),
        read_json(&example("cost.json")),
    );
    for key in ["X", "U", "noise"] {
        close(&samples[key], &s0[key], key);
    }
    for key in ["l", "lx", "lu", "lxx", "luu", "lux"] {
        close(&cost[key], &c0[key], key);
    }
}

#[test]
fn a_task_cost_needs_samples_in_the_task_layout() {
    let dir = Scratch::new("task");
    let call = Call {
        cost: None,
        extra: &["--task", "pusher", "--condition", "0"],
        ..Call::example("pilqr", &dir)
    };
    let line = assert_clean_error(&call.run());
    assert!(line.contains("task pusher has dX = 36, dU = 4"), "{line}");
    let call = Call {
        cost: None,
        ..Call::example("pilqr", &dir)
    };
    let line = assert_clean_error(&call.run());
    assert!(
        line.contains("--cost-derivatives") && line.contains("--task"),
        "{line}"
    );
}

#[test]
fn a_config_for_another_task_is_rejected() {
    let dir = Scratch::new("task-config");
    let call = Call {
        config: Some(dir.write("run.toml", "task = \"pusher\"\n")),
        extra: &["--task", "reacher"],
        ..Call::example("pilqr", &dir)
    };
    let line = assert_clean_error(&call.run());
    assert!(line.contains("task pusher but --task is reacher"), "{line}");
}
