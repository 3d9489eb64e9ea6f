//! The backward pass and the per-step search give the same bits at every SIMD level the CPU has
//! (`dense::Level`): results do not depend on the machine a run is on.

use crate::common::random_problem;
use dense::{with_level, Level};
use kl_lqr::{Dual, StepKlParams};
use lingauss::LinGaussPolicy;

fn policy_bits(p: &LinGaussPolicy) -> Vec<u64> {
    (0..p.horizon())
        .flat_map(|t| {
            let (gain, covar) = (p.gain(t), p.covar(t));
            let mut v: Vec<u64> = gain
                .col_iter()
                .flat_map(|c| c.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
                .collect();
            v.extend(p.offset(t).iter().map(|x| x.to_bits()));
            v.extend(
                covar
                    .col_iter()
                    .flat_map(|c| c.iter().map(|x| x.to_bits()).collect::<Vec<_>>()),
            );
            v
        })
        .collect()
}

#[test]
fn every_level_gives_the_same_bits() {
    // Sizes around the kernel's block edges (8 / 12 / 24 rows) and the pusher's.
    for (seed, t_len, dx, du) in [(1, 6, 5, 2), (2, 5, 13, 3), (3, 4, 25, 7), (4, 3, 36, 4)] {
        let prob = random_problem(seed, t_len, dx, du);
        let run = || {
            let mut solver = prob.solver();
            let traj = solver
                .backward_pass(Dual::Trajectory {
                    eta: 0.7,
                    max_ent: 0.0,
                })
                .map(policy_bits)
                .unwrap();
            let eps = vec![0.3; t_len];
            let sol = solver
                .solve_per_step(&vec![1.0; t_len], &eps, &StepKlParams::default())
                .unwrap();
            let kl: Vec<u64> = sol.kl_per_t.iter().map(|x| x.to_bits()).collect();
            (traj, policy_bits(&sol.policy), kl)
        };
        let levels = Level::supported();
        let first = with_level(levels[0], run);
        for &level in &levels[1..] {
            assert!(
                with_level(level, run) == first,
                "dX {dx}, dU {du}: {level:?} differs from {:?}",
                levels[0]
            );
        }
    }
}
