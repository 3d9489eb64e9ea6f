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
    /// The largest distance of the final state's sites from their targets,
    /// `max_k ‖p_{s_k} − o_k‖` (the plug's prong tips in their slots).
    MaxSiteError {
        /// `(site, target)` pairs, targets in the world frame.
        targets: Vec<(usize, Vector3<f64>)>,
    },
    /// The signed distance of the final state's site `site` from a box of half extents `half`
    /// centred on site `centre`, over the selected world axes: with
    /// `e_i = |p_i − c_i| − half_i`, outside the box the Euclidean distance
    /// `‖max(e, 0)‖`, inside minus the distance to the nearest face, `max_i e_i < 0` (the
    /// hockey puck in its goal: scored below 0).
    OutsideBox {
        /// The site that should end inside.
        site: usize,
        /// The site at the box's centre.
        centre: usize,
        /// Half extents along the world axes, m (≥ 0 on the selected axes).
        half: Vector3<f64>,
        /// Which world axes count (at least one).
        axes: [bool; 3],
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
        let sites: Vec<usize> = match &self.metric.kind {
            MetricKind::SiteDistance { a, b, .. } => vec![a.0, b.0],
            MetricKind::MaxSiteError { targets } if targets.is_empty() => {
                return Err(invalid(
                    format!("task {}.metric", self.name),
                    "MaxSiteError needs at least one site",
                ))
            }
            MetricKind::MaxSiteError { targets } => targets.iter().map(|t| t.0).collect(),
            MetricKind::EpisodeMinimum { index } if *index >= layout.dx() => {
                return Err(invalid(
                    format!("task {}.metric", self.name),
                    format!("state entry {index} does not exist (dX = {})", layout.dx()),
                ))
            }
            MetricKind::EpisodeMinimum { .. } => Vec::new(),
            MetricKind::OutsideBox { half, axes, .. }
                if !axes.iter().any(|&a| a)
                    || (0..3).any(|i| axes[i] && !(half[i] >= 0.0 && half[i].is_finite())) =>
            {
                return Err(invalid(
                    format!("task {}.metric", self.name),
                    "OutsideBox needs an axis and finite, non-negative half extents on its axes",
                ))
            }
            MetricKind::OutsideBox { site, centre, .. } => vec![*site, *centre],
        };
        if let Some(s) = sites.into_iter().find(|&s| s >= layout.nsites) {
            return Err(invalid(
                format!("task {}.metric", self.name),
                format!("site {s} does not exist (the model has {})", layout.nsites),
            ));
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

    /// The metric of a one-state episode `x_last` (`dX`): a [`MetricKind::SiteDistance`],
    /// [`MetricKind::MaxSiteError`] or [`MetricKind::OutsideBox`] is read from it, a
    /// [`MetricKind::EpisodeMinimum`] is its entry.
    pub fn metric(&self, x_last: &[f64]) -> Result<f64> {
        let layout = self.layout();
        if x_last.len() != layout.dx() {
            return Err(invalid(
                "metric: x",
                format!("length {} != dX {}", x_last.len(), layout.dx()),
            ));
        }
        let point = |(s, o): (usize, Vector3<f64>)| {
            let r = layout.site(s);
            Vector3::new(x_last[r.start], x_last[r.start + 1], x_last[r.start + 2]) - o
        };
        Ok(match &self.metric.kind {
            MetricKind::SiteDistance { a, b, axes } => {
                let d = point(*a) - point(*b);
                (0..3)
                    .filter(|&i| axes[i])
                    .map(|i| d[i] * d[i])
                    .sum::<f64>()
                    .sqrt()
            }
            MetricKind::EpisodeMinimum { index } => x_last[*index],
            MetricKind::MaxSiteError { targets } => targets
                .iter()
                .map(|&t| point(t).norm())
                .fold(f64::NEG_INFINITY, f64::max),
            MetricKind::OutsideBox {
                site,
                centre,
                half,
                axes,
            } => {
                let d = point((*site, Vector3::zeros())) - point((*centre, Vector3::zeros()));
                let e: Vec<f64> = (0..3)
                    .filter(|&i| axes[i])
                    .map(|i| d[i].abs() - half[i])
                    .collect();
                let outside = e.iter().map(|v| v.max(0.0).powi(2)).sum::<f64>().sqrt();
                let inside = e.iter().copied().fold(f64::NEG_INFINITY, f64::max).min(0.0);
                outside + inside
            }
        })
    }

    /// The metric of an episode's states `x` (`T × dX`): a site distance, site error or box
    /// distance of the last state, or the minimum of the entry over all of them.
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
            MetricKind::SiteDistance { .. }
            | MetricKind::MaxSiteError { .. }
            | MetricKind::OutsideBox { .. } => {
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

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Point3};
    use physics::{Body, Inertial, Joint, Scene, Site};

    /// A slide along x carrying two sites, 0.1 m apart in y.
    fn task(kind: MetricKind) -> Result<Task> {
        let mut s = Scene::new("slider", 0.01, 1);
        let body = s.add_body(
            Body::new(
                "slider",
                None,
                Isometry3::identity(),
                Inertial::diagonal(1.0, Vector3::zeros(), Vector3::repeat(0.1)),
            )
            .with_joint(Joint::slide("x", Vector3::x())),
        );
        for (name, y) in [("a", 0.0), ("b", 0.1)] {
            s.sites.push(Site {
                name: name.into(),
                body: Some(body),
                pos: Point3::new(0.0, y, 0.0),
            });
        }
        let model = Arc::new(Model::new(s)?);
        let task = Task {
            name: "slider".into(),
            horizon: 2,
            conditions: vec![Condition {
                model,
                initial: JointState::at_rest(vec![0.0]),
                cost: TaskCost { terms: Vec::new() },
            }],
            init: InitLqrParams::default(),
            metric: Metric {
                description: "largest site error, m",
                kind,
                success_below: 0.005,
            },
        };
        task.validate()?;
        Ok(task)
    }

    #[test]
    fn max_site_error_is_the_worst_final_site_distance() {
        let targets = vec![
            (0, Vector3::new(0.3, 0.0, 0.0)),
            (1, Vector3::new(0.3, 0.1, 0.004)),
        ];
        let t = task(MetricKind::MaxSiteError { targets }).unwrap();
        // x = [q, q̇, a (3), b (3), velocities (6)].
        let state = |q: f64| {
            let mut x = vec![0.0; t.dx()];
            let sites = t.conditions[0].model.site_positions(&[q]).unwrap();
            t.layout()
                .write(&JointState::at_rest(vec![q]), &sites, None, 0.01, &mut x);
            x
        };
        // 6 mm short of the targets along x: a is 6 mm off, b √(6² + 4²) mm.
        let x = state(0.294);
        let eb = (0.006f64.powi(2) + 0.004f64.powi(2)).sqrt();
        let m = t.metric(&x).unwrap();
        assert!((m - eb).abs() < 1e-15, "{m} vs {eb}");
        assert!(!t.solved(m));
        // Over an episode it is the last state's; the first one's is far larger.
        let x0 = state(0.0);
        let xs = faer::Mat::from_fn(2, t.dx(), |r, j| if r == 0 { x0[j] } else { x[j] });
        assert_eq!(t.episode_metric(xs.as_ref()).unwrap(), m);
        assert!(t.metric(&x0).unwrap() > 0.29);
        // Closer than 5 mm on both: solved.
        assert!(t.solved(t.metric(&state(0.2995)).unwrap()));
    }

    #[test]
    fn metrics_on_missing_sites_or_entries_are_rejected() {
        assert!(task(MetricKind::MaxSiteError { targets: vec![] }).is_err());
        assert!(task(MetricKind::MaxSiteError {
            targets: vec![(2, Vector3::zeros())]
        })
        .is_err());
        assert!(task(MetricKind::EpisodeMinimum { index: 14 }).is_err());
        assert!(task(MetricKind::EpisodeMinimum { index: 13 }).is_ok());
        let boxed = |centre: usize, half: f64, axes: [bool; 3]| {
            task(MetricKind::OutsideBox {
                site: 0,
                centre,
                half: Vector3::repeat(half),
                axes,
            })
        };
        assert!(boxed(1, 0.1, [true, true, false]).is_ok());
        assert!(boxed(2, 0.1, [true; 3]).is_err());
        assert!(boxed(1, -0.1, [true; 3]).is_err());
        assert!(boxed(1, f64::NAN, [true; 3]).is_err());
        assert!(boxed(1, 0.1, [false; 3]).is_err());
        let far = (5, Vector3::zeros());
        assert!(task(MetricKind::SiteDistance {
            a: far,
            b: (0, Vector3::zeros()),
            axes: [true; 3]
        })
        .is_err());
    }
}
