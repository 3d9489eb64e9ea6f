//! What a task is: per-condition models, initial states and costs, the horizon, the initial
//! controller and the success metric.

use std::sync::Arc;

use cost::{CostFunction, WeightedSum};
use faer::MatRef;
use kl_lqr::{init_lqr, InitLqrParams};
use lingauss::{CostDerivatives, LinGaussPolicy, TrajectorySamples};
use nalgebra::Vector3;
use physics::{JointState, Model};

use crate::error::{invalid, Result};
use crate::layout::StateLayout;

/// A cost term shared across threads.
pub type CostTerm = Arc<dyn CostFunction + Send + Sync>;

/// A task's cost: `Σ_k w_k ℓ^k` over its terms.
pub type TaskCost = WeightedSum<CostTerm>;

/// One training or test condition: the model (with the condition's object placements), the
/// initial joint state every rollout resets to, and the cost.
#[derive(Clone)]
pub struct Condition {
    /// The validated model of this condition.
    pub model: Arc<Model>,
    /// The joint state at `t = 0`.
    pub initial: JointState,
    /// The cost along a trajectory of this condition.
    pub cost: TaskCost,
}

impl std::fmt::Debug for Condition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Condition")
            .field("scene", &self.model.scene().name)
            .field("initial", &self.initial)
            .field("cost_terms", &self.cost.terms.len())
            .finish()
    }
}

/// A task metric, "solved" when below `success_below`.
#[derive(Clone, Debug, PartialEq)]
pub struct Metric {
    /// What the number means, for reports.
    pub description: &'static str,
    /// How it is read from an episode.
    pub kind: MetricKind,
    /// Success threshold (m, rad, as the kind's number).
    pub success_below: f64,
}

/// How a [`Metric`] is read from an episode's states.
#[derive(Clone, Debug, PartialEq)]
pub enum MetricKind {
    /// The distance between two points of the final state, `‖P((p_a − o_a) − (p_b − o_b))‖`,
    /// `p` site positions, `o` fixed offsets, `P` the selected axes.
    SiteDistance {
        /// First site and the offset subtracted from it.
        a: (usize, Vector3<f64>),
        /// Second site and its offset.
        b: (usize, Vector3<f64>),
        /// Which world axes count.
        axes: [bool; 3],
    },
    /// The smallest value of one state entry over the episode (the door's hinge angle).
    EpisodeMinimum {
        /// The state entry.
        index: usize,
    },
}

/// A task on any physics backend.
#[derive(Clone, Debug)]
pub struct Task {
    /// Short name (`reacher`, `pusher`).
    pub name: String,
    /// Time steps `T` per episode (the last action is costed, never executed).
    pub horizon: usize,
    /// The conditions, all with the same state and action layout.
    pub conditions: Vec<Condition>,
    /// Settings of the initial controller (`init_lqr`, docs/tasks.md §0.4), with explicit actuated
    /// indices.
    pub init: InitLqrParams,
    /// The success metric.
    pub metric: Metric,
}

impl Task {
    /// Checks that there is a condition, that all share the state and action dimensions and the
    /// control period, and that the horizon is at least 1.
    pub fn validate(&self) -> Result<()> {
        let first = self
            .conditions
            .first()
            .ok_or_else(|| invalid(format!("task {}", self.name), "has no condition"))?;
        if self.horizon == 0 {
            return Err(invalid(
                format!("task {}.horizon", self.name),
                "must be at least 1",
            ));
        }
        let (layout, nu) = (StateLayout::of(&first.model), first.model.nu());
        let dt = first.model.scene().control_period();
        for (c, cond) in self.conditions.iter().enumerate() {
            let m = &cond.model;
            if StateLayout::of(m) != layout || m.nu() != nu || m.scene().control_period() != dt {
                return Err(invalid(
                    format!("task {}.conditions[{c}]", self.name),
                    "differs from condition 0 in joints, sites, actuators or control period",
                ));
            }
            m.check_state(&cond.initial)?;
        }
        Ok(())
    }

    /// The state layout (of condition 0; all conditions share it).
    pub fn layout(&self) -> StateLayout {
        StateLayout::of(&self.conditions[0].model)
    }

    /// State dimension `dX`.
    pub fn dx(&self) -> usize {
        self.layout().dx()
    }

    /// Action dimension `dU`.
    pub fn du(&self) -> usize {
        self.conditions[0].model.nu()
    }

    /// Control period `dt`, s.
    pub fn dt(&self) -> f64 {
        self.conditions[0].model.scene().control_period()
    }

    /// The condition, or an error naming the index.
    pub fn condition(&self, c: usize) -> Result<&Condition> {
        self.conditions.get(c).ok_or_else(|| {
            invalid(
                "condition",
                format!(
                    "{c} does not exist (task {} has {})",
                    self.name,
                    self.conditions.len()
                ),
            )
        })
    }

    /// The state `x₀` (`dX`) of condition `c`: its joint state, the sites by forward kinematics,
    /// zero site velocities.
    pub fn initial_state(&self, c: usize) -> Result<Vec<f64>> {
        let cond = self.condition(c)?;
        let sites = cond.model.site_positions(&cond.initial.q)?;
        let layout = self.layout();
        let mut x = vec![0.0; layout.dx()];
        layout.write(&cond.initial, &sites, None, self.dt(), &mut x);
        Ok(x)
    }

    /// The initial controller of condition `c`: `init_lqr` about `x₀` with the task's settings.
    pub fn init_policy(&self, c: usize) -> Result<LinGaussPolicy> {
        let x0 = self.initial_state(c)?;
        Ok(init_lqr(
            &self.init,
            &x0,
            self.du(),
            self.dt(),
            self.horizon,
        )?)
    }

    /// The cost and its derivatives along every sample of condition `c`.
    pub fn cost_derivatives(
        &self,
        c: usize,
        samples: &TrajectorySamples,
    ) -> Result<Vec<CostDerivatives>> {
        Ok(cost::eval_samples(&self.condition(c)?.cost, samples)?)
    }

    /// The metric of a one-state episode `x_last` (`dX`): a [`MetricKind::SiteDistance`] is read
    /// from it, a [`MetricKind::EpisodeMinimum`] is its entry.
    pub fn metric(&self, x_last: &[f64]) -> Result<f64> {
        let layout = self.layout();
        if x_last.len() != layout.dx() {
            return Err(invalid(
                "metric: x",
                format!("length {} != dX {}", x_last.len(), layout.dx()),
            ));
        }
        Ok(match &self.metric.kind {
            MetricKind::SiteDistance { a, b, axes } => {
                let point = |(s, o): (usize, Vector3<f64>)| {
                    let r = layout.site(s);
                    Vector3::new(x_last[r.start], x_last[r.start + 1], x_last[r.start + 2]) - o
                };
                let d = point(*a) - point(*b);
                (0..3)
                    .filter(|&i| axes[i])
                    .map(|i| d[i] * d[i])
                    .sum::<f64>()
                    .sqrt()
            }
            MetricKind::EpisodeMinimum { index } => x_last[*index],
        })
    }

    /// The metric of an episode's states `x` (`T × dX`): a site distance of the last state, or
    /// the minimum of the entry over all of them.
    pub fn episode_metric(&self, x: MatRef<'_, f64>) -> Result<f64> {
        let dx = self.layout().dx();
        if x.ncols() != dx || x.nrows() == 0 {
            return Err(invalid(
                "episode_metric: x",
                format!(
                    "{} × {} states, the task needs T ≥ 1 rows of dX = {dx}",
                    x.nrows(),
                    x.ncols()
                ),
            ));
        }
        match &self.metric.kind {
            MetricKind::SiteDistance { .. } => {
                let last: Vec<f64> = (0..dx).map(|j| x[(x.nrows() - 1, j)]).collect();
                self.metric(&last)
            }
            MetricKind::EpisodeMinimum { index } => Ok((0..x.nrows())
                .map(|t| x[(t, *index)])
                .fold(f64::INFINITY, f64::min)),
        }
    }

    /// [`Task::episode_metric`] of every sample (`N` values).
    pub fn final_metrics(&self, samples: &TrajectorySamples) -> Result<Vec<f64>> {
        (0..samples.len())
            .map(|n| self.episode_metric(samples.x(n)))
            .collect()
    }

    /// Whether a metric value counts as solved.
    pub fn solved(&self, metric: f64) -> bool {
        metric < self.metric.success_below
    }
}
