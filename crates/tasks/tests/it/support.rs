//! Helpers the task test modules share.

use physics::{Engine, JointState, Model};
use tasks::pr2_arm::PR2_GAINS;
use tasks::{StateLayout, Task, Trajectory};

/// A state consistent with the kinematics at `q` (every joint), all velocities zero.
pub fn state_at(model: &Model, q: &[f64]) -> Vec<f64> {
    let layout = StateLayout::of(model);
    let mut x = vec![0.0; layout.dx()];
    let sites = model.site_positions(q).unwrap();
    layout.write(&JointState::at_rest(q.to_vec()), &sites, None, 0.05, &mut x);
    x
}

/// The initial controller of a task on the 7-DoF arm follows GPS's real-PR2 settings
/// (`init_var` 1, stiffness 0.5 / 0.25, final weight 50, gains `1/g`): it holds position, with
/// negative gains on each arm joint's own angle and its velocity at `x[velocities + i]` and
/// none on any other entry; `Σ_t = Q_uu⁻¹ ≤ init_var`, and at the last step, 50 × heavier with
/// nothing after it, `Q_uu = 50 / init_var`.
pub fn assert_real_pr2_controller(task: &Task, velocities: usize) {
    assert_eq!(
        (
            task.init.init_var,
            task.init.stiffness,
            task.init.stiffness_vel,
            task.init.final_weight
        ),
        (1.0, 0.5, 0.25, 50.0)
    );
    let pol = task.init_policy(0).unwrap();
    let last = task.horizon - 1;
    for i in 0..7 {
        assert_eq!(task.init.init_gains[i], 1.0 / PR2_GAINS[i]);
        assert!(pol.gain(0)[(i, i)] < 0.0, "K[{i},{i}]");
        assert!(pol.gain(0)[(i, velocities + i)] < 0.0);
        let own = [i, velocities + i];
        assert!((0..task.dx())
            .filter(|j| !own.contains(j))
            .all(|j| pol.gain(0)[(i, j)] == 0.0));
        assert!(pol.covar(0)[(i, i)] <= 1.0 && pol.covar(0)[(i, i)] > 0.0);
        assert!((pol.covar(last)[(i, i)] - 1.0 / 50.0).abs() < 1e-12);
    }
}

/// Every bit of a trajectory's states and actions.
fn bits(t: &Trajectory) -> Vec<u64> {
    let (x, u) = (&t.x, &t.u);
    (0..x.nrows())
        .flat_map(|i| (0..x.ncols()).map(move |j| x[(i, j)].to_bits()))
        .chain((0..u.nrows()).flat_map(|i| (0..u.ncols()).map(move |j| u[(i, j)].to_bits())))
        .collect()
}

/// `run` on condition 0's world repeats bit for bit in the same world (after its reset) and in
/// a freshly built one.
pub fn assert_repeats_bit_identical<E: Engine>(
    engine: &E,
    task: &Task,
    mut run: impl FnMut(&mut E::World) -> Trajectory,
) {
    let scene = task.conditions[0].model.scene().clone();
    let mut world = engine.build(&scene).unwrap();
    let first = bits(&run(&mut world));
    let reused = bits(&run(&mut world));
    let fresh = bits(&run(&mut engine.build(&scene).unwrap()));
    assert!(first == reused, "{}: a reused world repeats", engine.name());
    assert!(first == fresh, "{}: a fresh world repeats", engine.name());
}
