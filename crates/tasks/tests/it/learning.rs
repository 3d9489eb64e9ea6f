//! Learning check (issue: "a few iterations of LQR-FLM drive the reacher's tip to a target from
//! the test set to within 0.05 m"): LQR-FLM with the GMM dynamics prior on one reacher test
//! condition, samples from the ODE backend, seeded throughout.

use cost::eval_samples;
use dynfit::{ClusterInit, DynamicsPriorGmm, GmmPriorParams};
use physics_ode::OdeEngine;
use pilqr::{DynamicsModel, LqrFlm, LqrFlmConfig, SampleBatch, TrajectoryOptimizer};
use tasks::reacher::{self, ReacherConfig};
use tasks::sample_conditions;

const ITERATIONS: usize = 8;
const SAMPLES: usize = 10;

#[test]
fn lqr_flm_drives_the_reacher_tip_to_a_test_target() {
    let task = reacher::test_task(&ReacherConfig::default(), 1).unwrap();
    let engine = OdeEngine::default();
    let prior = DynamicsPriorGmm::new(GmmPriorParams::default()).unwrap();
    let mut algo = LqrFlm::new(
        task.init_policy(0).unwrap(),
        DynamicsModel::GmmPrior(Box::new(prior)),
        LqrFlmConfig::for_horizon(task.horizon),
    );
    let final_distance = |samples: &lingauss::TrajectorySamples| {
        let m = task.final_metrics(samples).unwrap();
        m.iter().sum::<f64>() / m.len() as f64
    };
    let mut distances = Vec::new();
    for it in 0..ITERATIONS {
        let batch = sample_conditions(
            &engine,
            &task,
            std::slice::from_ref(algo.policy()),
            SAMPLES,
            it as u64,
        )
        .unwrap();
        distances.push(final_distance(&batch[0]));
        let derivs = eval_samples(&task.conditions[0].cost, &batch[0]).unwrap();
        algo.iterate(
            &SampleBatch {
                samples: &batch[0],
                derivs: &derivs,
            },
            &ClusterInit::Seeded(it as u64),
        )
        .unwrap();
    }
    let last = sample_conditions(
        &engine,
        &task,
        std::slice::from_ref(algo.policy()),
        SAMPLES,
        99,
    )
    .unwrap();
    distances.push(final_distance(&last[0]));
    eprintln!("mean final tip-target distance per iteration: {distances:.4?}");
    assert!(
        distances[0] > 0.05,
        "the initial controller must not already reach: {}",
        distances[0]
    );
    assert!(
        *distances.last().unwrap() < 0.05,
        "after {ITERATIONS} iterations: {distances:.4?}"
    );
}
