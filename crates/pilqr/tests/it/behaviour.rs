//! The paper's claims in miniature (Chebotar et al. 2017, §5), on the synthetic time-varying point
//! mass of `pilqr::synthetic` (dX = 4 position/velocity, dU = 2, T = 20, dt = 0.2), 20 samples
//! per iteration, fixed seeds, regression dynamics:
//!
//! * with a smooth quadratic cost, PILQR and LQR-FLM reach the same cost (within 5 %) and the
//!   residual ratio of the quadratic model stays small;
//! * with a cost whose goal is a binary region (a step with zero gradient, invisible to the
//!   quadratic model) beside a weak quadratic pull past it, PILQR ends lower than LQR-FLM
//!   within 20 iterations, and PI² alone, with the same samples, has not got there.
//!
//! Costs are measured on 100 fresh samples of the final controller.

use cost::{eval_samples, CostConfig};
use dynfit::ClusterInit;
use lingauss::LinGaussPolicy;
use pilqr::synthetic::{binary_region_cost, point_mass, point_mass_initial_policy, smooth_cost};
use pilqr::{
    DynamicsModel, IterationReport, LqrFlm, LqrFlmConfig, Pi2Only, Pilqr, PilqrConfig, SampleBatch,
    TrajectoryOptimizer,
};

const T: usize = 20;
const DT: f64 = 0.2;
const N: usize = 20;
const ITERATIONS: usize = 20;

fn initial_policy() -> LinGaussPolicy {
    point_mass_initial_policy(T, 0.5).unwrap()
}

/// Runs `ITERATIONS` iterations; returns the reports and the final controller's mean cost on
/// 100 fresh samples.
fn train(
    alg: &mut dyn TrajectoryOptimizer,
    cost: &CostConfig,
    seed: u64,
) -> (Vec<IterationReport>, f64) {
    let sys = point_mass(T, DT);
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

fn pilqr() -> Pilqr {
    Pilqr::new(
        initial_policy(),
        DynamicsModel::Lr,
        PilqrConfig::for_horizon(T),
    )
}

fn lqr_flm() -> LqrFlm {
    LqrFlm::new(
        initial_policy(),
        DynamicsModel::Lr,
        LqrFlmConfig::for_horizon(T),
    )
}

#[test]
fn smooth_cost_pilqr_matches_lqr_flm() {
    let cost = smooth_cost();
    let (reports, c_pilqr) = train(&mut pilqr(), &cost, 1000);
    let (_, c_lqr) = train(&mut lqr_flm(), &cost, 1000);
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
    let cost = binary_region_cost();
    let (_, c_pilqr) = train(&mut pilqr(), &cost, 1000);
    let (_, c_lqr) = train(&mut lqr_flm(), &cost, 1000);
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
