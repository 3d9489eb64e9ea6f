//! Bullet's stepping is bit-reproducible: the same scene and controls give bit-identical
//! states in fresh worlds, after a reset whatever the world simulated before (resets recreate
//! the native world), and in worlds stepping concurrently on several threads.

use crate::common::*;
use physics::conformance::*;
use physics::{JointState, World};

fn fresh_rollout(seed: usize) -> Vec<u64> {
    sweeper_rollout_bits(&mut build(&sweeper()), seed).unwrap()
}

#[test]
fn repeated_and_reset_rollouts_are_bit_identical() {
    let a = fresh_rollout(0);
    assert_eq!(a, fresh_rollout(0));
    let contacts: u64 = a.chunks(9).map(|c| c[8]).sum();
    assert!(contacts > 0, "no contacts in the rollout");
    // A world that simulated something else first repeats a fresh world after a reset.
    let mut w = build(&sweeper());
    sweeper_rollout_bits(&mut w, 2).unwrap();
    w.reset(&JointState::at_rest(vec![0.0; 4])).unwrap();
    assert_eq!(sweeper_rollout_bits(&mut w, 0).unwrap(), a);
    assert_eq!(w.solver_fallbacks().unwrap(), 0);
}

#[test]
fn concurrent_worlds_match_serial() {
    let seeds = [0usize, 1, 2];
    let serial: Vec<Vec<u64>> = seeds.iter().map(|&s| fresh_rollout(s)).collect();
    let parallel: Vec<Vec<u64>> = std::thread::scope(|scope| {
        let handles: Vec<_> = seeds
            .iter()
            .flat_map(|&s| {
                [
                    scope.spawn(move || fresh_rollout(s)),
                    scope.spawn(move || fresh_rollout(s)),
                ]
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (k, p) in parallel.iter().enumerate() {
        assert_eq!(p, &serial[k / 2], "world {k}");
    }
}

#[test]
fn a_world_moves_between_threads() {
    let mut w = build(&sweeper());
    let (w, bits) = std::thread::spawn(move || {
        let bits = sweeper_rollout_bits(&mut w, 1).unwrap();
        (w, bits)
    })
    .join()
    .unwrap();
    assert_eq!(bits, fresh_rollout(1));
    std::thread::spawn(move || drop(w)).join().unwrap();
}
