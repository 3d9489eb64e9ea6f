//! The paper's claims in miniature (Chebotar et al. 2017, §5), on a synthetic time-varying point
//! mass (`pilqr::synthetic`; dX = 4 position/velocity, dU = 2, T = 20, dt = 0.2), 20 samples
//! per iteration, fixed seeds, regression dynamics:
//!
//! * with a smooth quadratic cost, PILQR and LQR-FLM reach the same cost (within 5 %) and the
//!   residual ratio of the quadratic model stays small;
//! * with a cost whose goal is a binary region (a step with zero gradient, invisible to the
//!   quadratic model) beside a weak quadratic pull past it, PILQR ends lower than LQR-FLM
//!   within 20 iterations, and PI² alone, with the same samples, has not got there.
//!
//! Costs are measured on 100 fresh samples of the final controller.
#![allow(non_snake_case)]

use cost::{
    eval_samples, CostAction, CostBinaryRegion, CostConfig, CostState, CostSum, Loss, Ramp,
    WeightedCost,
};
use dynfit::ClusterInit;
use faer::{Col, Mat};
use lingauss::LinGaussPolicy;
use pilqr::synthetic::SyntheticSystem;
use pilqr::{
    DynamicsModel, IterationReport, LqrFlm, LqrFlmConfig, Pi2Only, Pilqr, PilqrConfig, SampleBatch,
    TrajectoryOptimizer,
};

const T: usize = 20;
const DT: f64 = 0.2;
const N: usize = 20;
const ITERATIONS: usize = 20;

/// A point mass `p' = p + dt v`, `v' = v + dt u` with a slowly rotating velocity coupling.
fn system() -> SyntheticSystem {
    let (dx, du) = (4, 2);
    let A = (0..T - 1)
        .map(|t| {
            let wobble = 0.02 * (t as f64 * 0.7).sin();
            Mat::from_fn(dx, dx, |i, j| match (i, j) {
                (i, j) if i == j => 1.0,
                (0, 2) | (1, 3) => DT,
                (2, 3) => wobble,
                (3, 2) => -wobble,
                _ => 0.0,
            })
        })
        .collect();
    let B = (0..T - 1)
        .map(|_| Mat::from_fn(dx, du, |i, j| if i == j + 2 { DT } else { 0.0 }))
        .collect();
    SyntheticSystem {
        A,
        B,
        c: vec![Col::zeros(dx); T - 1],
        W_chol: vec![Mat::from_fn(dx, dx, |i, j| if i == j { 1e-3 } else { 0.0 }); T - 1],
        x0_mean: Col::zeros(dx),
        x0_std: Col::from_fn(dx, |_| 0.01),
    }
}

/// Zero gains and offsets, action standard deviation 0.5.
fn initial_policy() -> LinGaussPolicy {
    LinGaussPolicy::new(
        vec![Mat::zeros(2, 4); T],
        vec![Col::zeros(2); T],
        vec![Mat::from_fn(2, 2, |i, j| if i == j { 0.25 } else { 0.0 }); T],
    )
    .unwrap()
}

fn position_cost(goal: [f64; 2], w: f64) -> CostConfig {
    CostConfig::State(CostState {
        indices: Some(vec![0, 1]),
        target: goal.to_vec(),
        wp: vec![w, w],
        ramp: Ramp::Constant,
        wp_final_multiplier: 1.0,
        loss: Loss::l1l2(0.0, 1.0, 1e-5),
    })
}

fn sum(terms: Vec<CostConfig>) -> CostConfig {
    CostConfig::Sum(CostSum {
        terms: terms
            .into_iter()
            .map(|cost| WeightedCost { weight: 1.0, cost })
            .collect(),
    })
}

fn action_cost(w: f64) -> CostConfig {
    CostConfig::Action(CostAction { wu: vec![w, w] })
}

/// Runs `ITERATIONS` iterations; returns the reports and the final controller's mean cost on
/// 100 fresh samples.
fn train(
    alg: &mut dyn TrajectoryOptimizer,
    cost: &CostConfig,
    seed: u64,
) -> (Vec<IterationReport>, f64) {
    let sys = system();
    let mut reports = Vec::new();
    for it in 0..ITERATIONS {
        let samples = sys.rollout(alg.policy(), N, seed + it as u64).unwrap();
        let derivs = eval_samples(cost, &samples).unwrap();
        let batch = SampleBatch {
            samples: &samples,
            derivs: &derivs,
        };
        reports.push(
            alg.iterate(&batch, &ClusterInit::Seeded(it as u64))
                .unwrap(),
        );
    }
    let eval = sys.rollout(alg.policy(), 100, seed + 10_000).unwrap();
    let d = eval_samples(cost, &eval).unwrap();
    let mean = d.iter().map(|x| x.l().iter().sum::<f64>()).sum::<f64>() / 100.0;
    (reports, mean)
}

#[test]
fn smooth_cost_pilqr_matches_lqr_flm() {
    let cost = sum(vec![position_cost([1.0, 0.5], 1.0), action_cost(1e-2)]);
    let mut pilqr = Pilqr::new(
        initial_policy(),
        DynamicsModel::Lr,
        PilqrConfig::for_horizon(T),
    );
    let (reports, c_pilqr) = train(&mut pilqr, &cost, 1000);
    let mut lqr = LqrFlm::new(
        initial_policy(),
        DynamicsModel::Lr,
        LqrFlmConfig::for_horizon(T),
    );
    let (_, c_lqr) = train(&mut lqr, &cost, 1000);
    let start = reports[0].sampled_cost_mean;
    eprintln!("smooth: start {start:.3}, PILQR {c_pilqr:.3}, LQR-FLM {c_lqr:.3}");
    assert!(
        c_pilqr < 0.3 * start,
        "PILQR did not learn: {start} → {c_pilqr}"
    );
    assert!(
        (c_pilqr - c_lqr).abs() <= 0.05 * c_lqr,
        "PILQR {c_pilqr} vs LQR-FLM {c_lqr}: more than 5 % apart"
    );
    let ratios: Vec<f64> = reports.iter().filter_map(|r| r.residual_ratio).collect();
    eprintln!("smooth: residual ratios {ratios:.3?}");
    assert!(
        ratios.len() == ITERATIONS - 1 && ratios.iter().all(|&r| r < 0.1),
        "the quadratic model should explain a quadratic cost (the rule shrinks ε above 0.2): {ratios:?}"
    );
}

#[test]
fn binary_region_pilqr_beats_lqr_flm_and_pi2_alone() {
    // A weak quadratic pull towards (1.4, 0) and a region of L1 radius 0.4 around (1, 0)
    // costing 2 per step outside it: the optimum stays in the region, which the quadratic model
    // cannot see.
    let region = CostConfig::BinaryRegion(CostBinaryRegion {
        indices: Some(vec![0, 1]),
        target: vec![1.0, 0.0],
        max_distance: 0.4,
        inside_cost: 0.0,
        outside_cost: 2.0,
    });
    let cost = sum(vec![
        position_cost([1.4, 0.0], 0.1),
        region,
        action_cost(1e-3),
    ]);
    let mut pilqr = Pilqr::new(
        initial_policy(),
        DynamicsModel::Lr,
        PilqrConfig::for_horizon(T),
    );
    let (_, c_pilqr) = train(&mut pilqr, &cost, 1000);
    let mut lqr = LqrFlm::new(
        initial_policy(),
        DynamicsModel::Lr,
        LqrFlmConfig::for_horizon(T),
    );
    let (_, c_lqr) = train(&mut lqr, &cost, 1000);
    let mut pi2 = Pi2Only::new(initial_policy(), pi2::Pi2Params::default());
    let (_, c_pi2) = train(&mut pi2, &cost, 1000);
    eprintln!("binary: PILQR {c_pilqr:.3}, LQR-FLM {c_lqr:.3}, PI² {c_pi2:.3}");
    assert!(
        c_pilqr < 0.7 * c_lqr,
        "PILQR {c_pilqr} not clearly below LQR-FLM {c_lqr}"
    );
    assert!(
        c_pilqr < c_pi2,
        "PI² alone ({c_pi2}) reached PILQR's cost ({c_pilqr}) with the same samples"
    );
}
