//! The paper's three-way comparison in miniature: PILQR, LQR-FLM and PI² on the synthetic point
//! mass of `pilqr::synthetic` (T = 20, dt = 0.2, 20 samples per iteration, 20 iterations, the
//! same seeds for all three), with a smooth quadratic cost and with a binary goal region the
//! quadratic model cannot see. Prints the sampled cost per iteration and a summary table of the
//! final controllers' cost on 100 fresh samples. `make demo` runs it.
//!
//! ```sh
//! cargo run --release -p pilqr --example compare
//! ```

use cost::{eval_samples, CostConfig};
use dynfit::ClusterInit;
use pilqr::synthetic::{binary_region_cost, point_mass, point_mass_initial_policy, smooth_cost};
use pilqr::{
    DynamicsModel, LqrFlm, LqrFlmConfig, Pi2Only, Pilqr, PilqrConfig, SampleBatch,
    TrajectoryOptimizer,
};

const T: usize = 20;
const DT: f64 = 0.2;
const N: usize = 20;
const ITERATIONS: usize = 20;
const SEED: u64 = 1000;

/// Trains `alg` and returns its final cost on 100 fresh samples.
fn run(
    alg: &mut dyn TrajectoryOptimizer,
    cost: &CostConfig,
) -> Result<f64, Box<dyn std::error::Error>> {
    let sys = point_mass(T, DT);
    let mut curve = Vec::new();
    for it in 0..ITERATIONS {
        let samples = sys.rollout(alg.policy(), N, SEED + it as u64)?;
        let derivs = eval_samples(cost, &samples)?;
        let batch = SampleBatch {
            samples: &samples,
            derivs: &derivs,
        };
        curve.push(
            alg.iterate(&batch, &ClusterInit::Seeded(it as u64))?
                .sampled_cost_mean,
        );
    }
    let eval = sys.rollout(alg.policy(), 100, SEED + 10_000)?;
    let d = eval_samples(cost, &eval)?;
    let final_cost = d.iter().map(|x| x.l().iter().sum::<f64>()).sum::<f64>() / 100.0;
    let shown: Vec<String> = curve
        .iter()
        .step_by(2)
        .map(|c| format!("{c:6.2}"))
        .collect();
    println!(
        "  {:<8} {}   final {final_cost:6.2}",
        alg.name(),
        shown.join(" ")
    );
    Ok(final_cost)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!(
        "PILQR vs LQR-FLM vs PI² on a synthetic point mass ({N} samples x {ITERATIONS} iterations)"
    );
    println!("sampled cost per iteration (every other one), then the final controller's cost:\n");
    let mut table = Vec::new();
    for (name, cost) in [
        ("smooth quadratic", smooth_cost()),
        ("binary goal region", binary_region_cost()),
    ] {
        println!("cost: {name}");
        let policy = point_mass_initial_policy(T, 0.5)?;
        let mut p = Pilqr::new(
            policy.clone(),
            DynamicsModel::Lr,
            PilqrConfig::for_horizon(T),
        );
        let mut l = LqrFlm::new(
            policy.clone(),
            DynamicsModel::Lr,
            LqrFlmConfig::for_horizon(T),
        );
        let mut q = Pi2Only::new(policy, pi2::Pi2Params::default());
        let finals = [
            run(&mut p, &cost)?,
            run(&mut l, &cost)?,
            run(&mut q, &cost)?,
        ];
        table.push((name, finals));
        println!();
    }
    println!("| cost | PILQR | LQR-FLM | PI² |\n| --- | --- | --- | --- |");
    for (name, [p, l, q]) in table {
        println!("| {name} | {p:.2} | {l:.2} | {q:.2} |");
    }
    println!(
        "\nWith the smooth cost the model-based step does the work and PILQR matches LQR-FLM;"
    );
    println!(
        "with the goal region the quadratic model is blind to the step and PILQR's PI² correction"
    );
    println!("finds it, while PI² alone has not learnt it with the same samples.");
    Ok(())
}
