//! `dWorldStep` is bit-reproducible: the same scene and controls give bit-identical states,
//! in fresh worlds, after a reset, and in worlds stepping concurrently on several threads
//! (each world has its own threading implementation; every thread its ODE data).

use crate::common::*;
use physics::{JointState, World};

fn fresh_rollout(seed: usize) -> Vec<u64> {
    sweeper_rollout_bits(&mut build(&sweeper()), seed).unwrap()
}

#[test]
fn repeated_rollouts_are_bit_identical() {
    let a = fresh_rollout(0);
    let b = fresh_rollout(0);
    assert_eq!(a, b);
    // Contacts happened (the rollout exercises the contact path).
    let contacts: u64 = a.chunks(9).map(|c| c[8]).sum();
    assert!(contacts > 0, "no contacts in the rollout");
    // A reset world repeats itself too.
    let mut w = build(&sweeper());
    let first = sweeper_rollout_bits(&mut w, 0).unwrap();
    w.reset(&JointState::at_rest(vec![0.0; 4])).unwrap();
    assert_eq!(sweeper_rollout_bits(&mut w, 0).unwrap(), first);
    assert_eq!(first, a);
}

#[test]
fn concurrent_worlds_match_serial() {
    let seeds = [0usize, 1, 2];
    let serial: Vec<Vec<u64>> = seeds.iter().map(|&s| fresh_rollout(s)).collect();
    for round in 0..3 {
        let parallel: Vec<Vec<u64>> = std::thread::scope(|scope| {
            let handles: Vec<_> = seeds
                .iter()
                .flat_map(|&s| {
                    // Two worlds per seed: six worlds stepping at once.
                    [
                        scope.spawn(move || fresh_rollout(s)),
                        scope.spawn(move || fresh_rollout(s)),
                    ]
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for (k, p) in parallel.iter().enumerate() {
            assert_eq!(p, &serial[k / 2], "round {round}, world {k}");
        }
    }
}

#[test]
fn a_world_moves_between_threads() {
    // Built here, stepped on another thread, dropped on a third.
    let mut w = build(&sweeper());
    let first = std::thread::spawn(move || {
        let bits = sweeper_rollout_bits(&mut w, 1).unwrap();
        (w, bits)
    })
    .join()
    .unwrap();
    let (mut w, bits) = first;
    assert_eq!(bits, fresh_rollout(1));
    w.reset(&JointState::at_rest(vec![0.0; 4])).unwrap();
    std::thread::spawn(move || drop(w)).join().unwrap();
}
