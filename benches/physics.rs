//! Physics and rollout throughput on both backends (ODE and Bullet, measured in one run so that
//! their ratio is meaningful): control steps of each task's world (reported as physics steps
//! per second), and whole-batch rollouts of the tasks' initial controllers (samples per second)
//! on 1 and 2 rayon threads. The share of rollout time spent inside the engine is measured
//! with `perf` on the `rollout` group (benches/README.md).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use physics::{Engine, World};
use physics_bullet::BulletEngine;
use physics_ode::OdeEngine;
use tasks::{pusher, reacher, sample_conditions, Task};

/// The tasks at their default physics step, and the pusher at h = 0.01 s (5 substeps), the
/// largest step both engines pass the MuJoCo yardstick with; each with its bench name.
fn tasks_under_test() -> Vec<(String, Task)> {
    let coarse = pusher::PusherConfig {
        substeps: 5,
        ..pusher::PusherConfig::default()
    };
    vec![
        (
            "reacher".into(),
            reacher::task(&reacher::ReacherConfig::default()).expect("reacher"),
        ),
        (
            "pusher".into(),
            pusher::task(&pusher::PusherConfig::default()).expect("pusher"),
        ),
        (
            "pusher-h0.01".into(),
            pusher::task(&coarse).expect("pusher"),
        ),
    ]
}

fn bench_steps(c: &mut Criterion) {
    let mut group = c.benchmark_group("physics_step");
    for (name, task) in tasks_under_test() {
        steps(&mut group, &OdeEngine::default(), &name, &task);
        steps(&mut group, &BulletEngine::default(), &name, &task);
    }
    group.finish();
}

fn steps<E: Engine>(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    engine: &E,
    name: &str,
    task: &Task,
) {
    {
        let cond = &task.conditions[0];
        let mut world = engine.build(cond.model.scene()).expect("world");
        let substeps = cond.model.scene().substeps;
        group.throughput(Throughput::Elements(substeps as u64));
        // A fixed, moderately exciting control: the worlds stay well inside their limits.
        let ctrl: Vec<f64> = (0..task.du()).map(|i| 0.3 * (i as f64 + 1.0)).collect();
        let zero = vec![0.0; task.du()];
        group.bench_function(format!("{}/{name}", engine.name()), |b| {
            let mut n = 0u64;
            b.iter(|| {
                // Reset every full episode so the arm never drifts into a limit or diverges.
                if n.is_multiple_of(task.horizon as u64) {
                    world.reset(&cond.initial).expect("reset");
                }
                n += 1;
                let u = if n.is_multiple_of(2) { &ctrl } else { &zero };
                world.step(u).expect("step");
            })
        });
    }
}

fn bench_rollouts(c: &mut Criterion) {
    let mut group = c.benchmark_group("rollout");
    group.sample_size(10);
    for (name, task) in tasks_under_test() {
        rollouts(&mut group, &OdeEngine::default(), &name, &task);
        rollouts(&mut group, &BulletEngine::default(), &name, &task);
    }
    group.finish();
}

fn rollouts<E: Engine>(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    engine: &E,
    name: &str,
    task: &Task,
) {
    {
        let policies: Vec<_> = (0..task.conditions.len())
            .map(|c| task.init_policy(c).expect("policy"))
            .collect();
        let samples = 20;
        group.throughput(Throughput::Elements((samples * policies.len()) as u64));
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            let id = format!("{}/{name}/threads{threads}", engine.name());
            group.bench_function(id, |b| {
                b.iter(|| {
                    pool.install(|| sample_conditions(engine, task, &policies, samples, 7))
                        .expect("rollouts")
                })
            });
        }
    }
}

criterion_group!(benches, bench_steps, bench_rollouts);
criterion_main!(benches);
