//! A run saved after an iteration (`state()`, JSON) and restored in a new driver (`from_state`)
//! continues with bit-identical numbers: PILQR with the GMM dynamics prior, LQR-FLM with its
//! improvement rule's memory of the previous iteration, and PI².

use cost::eval_samples;
use dynfit::{ClusterInit, DynamicsPriorGmm, GmmPriorParams};
use lingauss::LinGaussPolicy;
use pilqr::synthetic::{binary_region_cost, point_mass, point_mass_initial_policy};
use pilqr::{
    DynamicsModel, LqrFlm, LqrFlmConfig, LqrFlmState, Pi2Only, Pi2OnlyState, Pilqr, PilqrConfig,
    PilqrState, SampleBatch, TrajectoryOptimizer,
};

const T: usize = 20;

fn driver() -> Pilqr {
    let prior = DynamicsPriorGmm::new(GmmPriorParams {
        max_clusters: 4,
        min_samples_per_cluster: 20,
        max_samples: 20,
        ..GmmPriorParams::default()
    })
    .unwrap();
    Pilqr::new(
        point_mass_initial_policy(T, 0.5).unwrap(),
        DynamicsModel::GmmPrior(Box::new(prior)),
        PilqrConfig::for_horizon(T),
    )
}

fn step(d: &mut dyn TrajectoryOptimizer, it: u64) {
    let sys = point_mass(T, 0.2);
    let cost = binary_region_cost();
    let samples = sys.rollout(d.policy(), 20, 500 + it).unwrap();
    let derivs = eval_samples(&cost, &samples).unwrap();
    let batch = SampleBatch {
        samples: &samples,
        derivs: &derivs,
    };
    d.iterate(&batch, &ClusterInit::Seeded(it)).unwrap();
}

fn bits(p: &LinGaussPolicy) -> Vec<u64> {
    let mut out = Vec::new();
    for t in 0..p.horizon() {
        for m in [p.gain(t), p.covar(t), p.chol(t), p.precision(t)] {
            out.extend(
                m.col_iter()
                    .flat_map(|c| c.iter().map(|v| v.to_bits()).collect::<Vec<_>>()),
            );
        }
        out.extend(p.offset(t).iter().map(|v| v.to_bits()));
    }
    out
}

#[test]
fn resumed_run_is_bit_identical() {
    let mut straight = driver();
    for it in 0..3 {
        step(&mut straight, it);
    }
    let mut first = driver();
    for it in 0..2 {
        step(&mut first, it);
    }
    let json = serde_json::to_string(&first.state()).unwrap();
    drop(first);
    let state: PilqrState = serde_json::from_str(&json).unwrap();
    assert_eq!(state.iteration, 2);
    let mut resumed = Pilqr::from_state(state, PilqrConfig::for_horizon(T)).unwrap();
    step(&mut resumed, 2);
    assert_eq!(bits(resumed.policy()), bits(straight.policy()));
    let eta_bits = |d: &Pilqr| d.eta().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(eta_bits(&resumed), eta_bits(&straight));
    assert_eq!(resumed.step_mult(), straight.step_mult());
}

#[test]
fn a_state_of_the_wrong_length_is_an_input_error() {
    let mut state = driver().state();
    state.eta.pop();
    assert!(matches!(
        Pilqr::from_state(state, PilqrConfig::for_horizon(T)),
        Err(pilqr::PilqrError::Input(_))
    ));
}

#[test]
fn resumed_lqr_flm_and_pi2_runs_are_bit_identical() {
    let lqr = || {
        LqrFlm::new(
            point_mass_initial_policy(T, 0.5).unwrap(),
            DynamicsModel::Lr,
            LqrFlmConfig::for_horizon(T),
        )
    };
    let mut straight = lqr();
    for it in 0..3 {
        step(&mut straight, it);
    }
    let mut first = lqr();
    for it in 0..2 {
        step(&mut first, it);
    }
    let state: LqrFlmState =
        serde_json::from_str(&serde_json::to_string(&first.state()).unwrap()).unwrap();
    assert!(state.previous.is_some());
    let mut resumed = LqrFlm::from_state(state, LqrFlmConfig::for_horizon(T)).unwrap();
    step(&mut resumed, 2);
    assert_eq!(bits(resumed.policy()), bits(straight.policy()));

    let pi2 = || {
        Pi2Only::new(
            point_mass_initial_policy(T, 0.5).unwrap(),
            pi2::Pi2Params::default(),
        )
    };
    let mut straight = pi2();
    for it in 0..3 {
        step(&mut straight, it);
    }
    let mut first = pi2();
    for it in 0..2 {
        step(&mut first, it);
    }
    let state: Pi2OnlyState =
        serde_json::from_str(&serde_json::to_string(&first.state()).unwrap()).unwrap();
    let mut resumed = Pi2Only::from_state(state, pi2::Pi2Params::default());
    step(&mut resumed, 2);
    assert_eq!(bits(resumed.policy()), bits(straight.policy()));
}
