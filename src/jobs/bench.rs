//! `psonn bench`: forward passes per second and time per PSO iteration inside the resident loop,
//! per backend, network and size, with the GPU/CPU ratio measured in the same run, under a
//! fixed-iteration, fixed-time or fixed-evaluation budget, and the break-even swarm size where
//! the GPU overtakes the CPU. With the simulation fit a case is a NARX network simulated over
//! one window of `samples` steps (a step is one forward pass, so the rate is particle·steps per
//! second).

use std::collections::BTreeMap;
use std::time::Instant;

use rand::{rngs::StdRng, Rng, SeedableRng};
use serde::Serialize;

use crate::backend::{Backend, Objective, StateSpaceSimulation, SwarmJob};
use crate::data::Samples;
use crate::data::{normalise::Range, Column};
use crate::error::{ConfigError, Error};
use crate::identification::narx::Lags;
use crate::identification::simulation::{SimulationObjective, Window};
use crate::net::{self, MlpLayout, Numerics, OutputActivation};
use crate::optim::PsoConfig;
use psonn_fallback::ss_sim::StateSpaceLayout;

/// How much work each case gets.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", content = "value", rename_all = "lowercase")]
pub enum Budget {
    /// This many timed iterations.
    Iterations(u32),
    /// As many iterations as fit in this many seconds.
    Seconds(f64),
    /// particles × iterations ≈ this many network evaluations.
    Evaluations(u64),
}

/// What to measure.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchPlan {
    /// Networks (layer lists).
    pub networks: Vec<Vec<usize>>,
    /// Swarm sizes.
    pub particles: Vec<usize>,
    /// Training-set sizes.
    pub samples: Vec<usize>,
    /// The budget per case (after one untimed warm-up iteration).
    pub budget: Budget,
    /// Seed of the synthetic data and swarm.
    pub seed: u64,
    /// Arithmetic of the evaluation.
    pub numerics: Numerics,
    /// One-step E_T of a static network, or the simulation error of a NARX one with these lags.
    pub simulation: Option<Lags>,
    /// With the simulation fit: a neural state-space model of this many states in place of the
    /// NARX network (its encoder reads the lags' past inputs and outputs, f and g have the
    /// network's hidden size).
    pub state_space: Option<usize>,
}

impl BenchPlan {
    /// Checks sizes and the budget.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.particles.is_empty() || self.samples.is_empty() || self.networks.is_empty() {
            return Err(ConfigError::new(
                "particles",
                "give at least one network, swarm size and sample count",
            ));
        }
        if let Some(lags) = self.simulation {
            if self.numerics != Numerics::Exact {
                return Err(ConfigError::new(
                    "numerics",
                    "the simulation error runs exact numerics only",
                ));
            }
            let n_in = lags.inputs + lags.outputs;
            if let Some(bad) = self
                .networks
                .iter()
                .find(|l| l.first() != Some(&n_in) || l.last() != Some(&1))
            {
                return Err(ConfigError::new(
                    "layers",
                    format!("⟨fit=simulation⟩ benches one input and one output: with ⟨lags={},{}⟩ the network is {n_in},…,1, got {bad:?}", lags.inputs, lags.outputs),
                ));
            }
        }
        if let Some(states) = self.state_space {
            let Some(lags) = self.simulation else {
                return Err(ConfigError::new(
                    "model",
                    "a state-space model is benched on the simulation fit: ⟨fit=simulation⟩",
                ));
            };
            if states == 0 || lags.inputs != lags.outputs {
                return Err(ConfigError::new(
                    "states",
                    format!("a state-space bench needs at least one state and ⟨lags=N,N⟩, got {states} states and ⟨lags={},{}⟩", lags.inputs, lags.outputs),
                ));
            }
            if let Some(bad) = self.networks.iter().find(|l| l.len() != 3) {
                return Err(ConfigError::new(
                    "layers",
                    format!("a state-space model's f and g have one hidden layer, got {bad:?}"),
                ));
            }
        }
        if let Some(&s) = self.samples.iter().find(|&&s| s == 0 || s > 10_000_000) {
            return Err(ConfigError::new(
                "samples",
                format!("sample counts must be 1 to 10000000, got {s}"),
            ));
        }
        match self.budget {
            Budget::Iterations(n) if n == 0 || n > 100_000 => Err(ConfigError::new(
                "iterations",
                format!("must be 1 to 100000, got {n}"),
            )),
            Budget::Seconds(s) if !(s.is_finite() && s > 0.0 && s <= 3600.0) => Err(
                ConfigError::new("budget-seconds", format!("must be in (0, 3600], got {s}")),
            ),
            Budget::Evaluations(0) => {
                Err(ConfigError::new("budget-evaluations", "must be positive"))
            }
            _ => Ok(()),
        }
    }
}

/// One measured case.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BenchRow {
    /// `cpu`, `gpu` or `software-gpu` (see [`crate::backend::BackendInfo`]).
    pub backend: String,
    /// The adapter and its graphics API (or the CPU's description); a lavapipe figure is a CPU
    /// driver's, not a GPU's.
    pub adapter: String,
    /// `exact` or `fast`.
    pub numerics: String,
    /// The GPU evaluation's kernel: the network's shape (`workgroup`, `thread`, `split`,
    /// `wide`), or `narx-sim` for the simulation objective; `None` on the CPU.
    pub kernel: Option<String>,
    /// `one-step` (E_T over `samples` samples) or `simulation` (one window of `samples` steps).
    pub fit: String,
    /// The network.
    pub layers: Vec<usize>,
    /// Swarm size.
    pub particles: usize,
    /// Training samples.
    pub samples: usize,
    /// Timed iterations.
    pub iterations: u32,
    /// Forward passes (particles × samples × iterations) per second: particle·steps per second
    /// under the simulation fit.
    pub forward_passes_per_s: f64,
    /// Wall time per PSO iteration, seconds.
    pub seconds_per_iteration: f64,
    /// This row's forward passes per second over the CPU backend's at the same case, if measured.
    pub speedup_over_cpu: Option<f64>,
}

/// A case a backend refused or failed (a CPU driver's loop cap, memory): the others still run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Refused {
    /// `cpu`, `gpu` or `software-gpu`.
    pub backend: String,
    /// The network.
    pub layers: Vec<usize>,
    /// Swarm size.
    pub particles: usize,
    /// Training samples (steps under the simulation fit).
    pub samples: usize,
    /// Why.
    pub reason: String,
}

/// What a bench measured, and what it could not.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Measured {
    /// One row per backend and case measured.
    pub rows: Vec<BenchRow>,
    /// The cases a backend refused.
    pub refused: Vec<Refused>,
}

/// Per (network, samples): the smallest measured swarm at which the GPU is faster than the CPU.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BreakEven {
    /// The network.
    pub layers: Vec<usize>,
    /// Training samples.
    pub samples: usize,
    /// Whether a CPU row exists to compare with at some size of this case.
    pub compared: bool,
    /// The smallest measured swarm size where the GPU row beats the CPU row (None: none did, or
    /// nothing was compared).
    pub particles: Option<usize>,
}

/// The break-even sizes of `rows`, per case with a GPU row (`compared` false where no CPU row
/// was measured beside it).
pub fn break_even(rows: &[BenchRow]) -> Vec<BreakEven> {
    let mut cases: BTreeMap<(Vec<usize>, usize), Vec<&BenchRow>> = BTreeMap::new();
    for r in rows.iter().filter(|r| r.backend != "cpu") {
        cases
            .entry((r.layers.clone(), r.samples))
            .or_default()
            .push(r);
    }
    cases
        .into_iter()
        .map(|((layers, samples), mut rs)| {
            rs.sort_by_key(|r| r.particles);
            let particles = rs
                .iter()
                .find(|r| r.speedup_over_cpu.is_some_and(|s| s > 1.0))
                .map(|r| r.particles);
            BreakEven {
                layers,
                samples,
                compared: rs.iter().any(|r| r.speedup_over_cpu.is_some()),
                particles,
            }
        })
        .collect()
}

/// Measures every backend on every case of `plan`. A case a backend refuses (a CPU driver's
/// loop cap) is recorded and the others still run; an error only when nothing was measured.
pub fn run(
    plan: &BenchPlan,
    backends: &[&dyn Backend],
    progress: &mut dyn FnMut(&BenchRow),
) -> Result<Measured, Error> {
    plan.validate()?;
    let mut rng = StdRng::seed_from_u64(plan.seed);
    let mut rows: Vec<BenchRow> = Vec::new();
    let mut refused: Vec<Refused> = Vec::new();
    let mut first_error: Option<Error> = None;
    for layers in &plan.networks {
        let layout =
            net::layout(layers, 1.0, OutputActivation::Linear)?.with_numerics(plan.numerics);
        for &n in &plan.samples {
            let (n_in, n_out) = (layout.inputs(), layout.outputs());
            let data = Samples {
                x: (0..n * n_in).map(|_| rng.random::<f32>()).collect(),
                y: (0..n * n_out).map(|_| rng.random::<f32>()).collect(),
                len: n,
            };
            let simulated = plan
                .simulation
                .map(|lags| simulation_case(&layout, lags, n, &mut rng));
            let state_space = plan
                .state_space
                .zip(simulated.as_ref())
                .map(|(states, narx)| state_space_case(narx, states, layers[1], &mut rng));
            let dims = state_space
                .as_ref()
                .map_or(layout.params(), |ss| ss.layout.params());
            for &particles in &plan.particles {
                let limit = match plan.budget {
                    Budget::Iterations(k) => k,
                    Budget::Seconds(_) => 100_000,
                    Budget::Evaluations(e) => (e / particles as u64).clamp(1, 100_000) as u32,
                };
                let cfg = PsoConfig {
                    particles,
                    iterations: limit + 1,
                    ..Default::default()
                };
                cfg.validate(dims)?;
                let mut cpu_rate = None;
                for backend in backends {
                    let objective = match (&state_space, &simulated) {
                        (Some(ss), _) => Objective::state_space(ss),
                        (None, Some(s)) => Objective::simulation(s.problem()),
                        (None, None) => Objective::network(&layout, &data),
                    };
                    let timed = (|| -> Result<(u32, f64), Error> {
                        let mut swarm = backend.start_swarm(SwarmJob {
                            objective,
                            params: cfg.swarm_params(plan.seed),
                            resume: None,
                        })?;
                        swarm.run(1)?;
                        let start = Instant::now();
                        let mut done = 0u32;
                        while done < limit {
                            let step = match plan.budget {
                                Budget::Seconds(_) => 16.min(limit - done),
                                _ => limit - done,
                            };
                            let ran = swarm.run(step)?.len() as u32;
                            done += ran;
                            if ran == 0
                                || matches!(plan.budget, Budget::Seconds(s) if start.elapsed().as_secs_f64() >= s)
                            {
                                break;
                            }
                        }
                        Ok((done, start.elapsed().as_secs_f64().max(1e-9)))
                    })();
                    let info = backend.info();
                    let (done, secs) = match timed {
                        Ok(t) => t,
                        Err(e) => {
                            refused.push(Refused {
                                backend: info.kind.clone(),
                                layers: layers.clone(),
                                particles,
                                samples: n,
                                reason: e.to_string(),
                            });
                            first_error.get_or_insert(e);
                            continue;
                        }
                    };
                    let rate = (particles * n) as f64 * done as f64 / secs;
                    if info.kind == "cpu" {
                        cpu_rate = Some(rate);
                    }
                    let row = BenchRow {
                        backend: info.kind.clone(),
                        adapter: info.label(),
                        numerics: plan.numerics.name().into(),
                        kernel: match (&simulated, info.kind.as_str()) {
                            (None, _) => backend.eval_kernel(&layout, particles, n),
                            (Some(_), "cpu") => None,
                            // The simulation objectives' kernels: one invocation per particle.
                            (Some(_), _) if state_space.is_some() => Some("ss-sim".into()),
                            (Some(_), _) => Some("narx-sim".into()),
                        },
                        fit: if simulated.is_some() {
                            "simulation"
                        } else {
                            "one-step"
                        }
                        .into(),
                        layers: layers.clone(),
                        particles,
                        samples: n,
                        iterations: done,
                        forward_passes_per_s: rate,
                        seconds_per_iteration: secs / done.max(1) as f64,
                        speedup_over_cpu: cpu_rate.filter(|_| info.kind != "cpu").map(|c| rate / c),
                    };
                    progress(&row);
                    rows.push(row);
                }
            }
        }
    }
    match first_error {
        Some(e) if rows.is_empty() => Err(e),
        _ => Ok(Measured { rows, refused }),
    }
}

/// A simulation case: `layout` (lags.inputs + lags.outputs inputs, one output) simulated over one
/// window of `steps` steps of a first-order nonlinear system driven by uniform noise (also the
/// criterion bench's case).
pub fn simulation_case(
    layout: &MlpLayout,
    lags: Lags,
    steps: usize,
    rng: &mut StdRng,
) -> SimulationObjective {
    let n = steps + lags.start();
    let u: Vec<f64> = (0..n).map(|_| rng.random::<f64>()).collect();
    let mut y = vec![0.5; n];
    for t in 1..n {
        y[t] = 0.7 * y[t - 1] + 0.3 * u[t - 1] * u[t - 1];
    }
    let unit = |name: &str| Column {
        name: name.into(),
        range: Range { min: 0.0, max: 1.0 },
    };
    SimulationObjective::new(
        layout,
        lags,
        (&[&u], &[unit("u")]),
        (&[&y], &[unit("y")]),
        vec![Window {
            start: lags.start(),
            len: steps,
        }],
    )
}

/// A state-space case on a simulation case's series and window: `states` states, f and g of
/// `hidden` neurons, an encoder of the case's lags, parameters uniform in ±0.1 (a model that
/// neither diverges nor sits still, so every step costs what a fit's steps cost).
pub fn state_space_case(
    narx: &SimulationObjective,
    states: usize,
    hidden: usize,
    rng: &mut StdRng,
) -> StateSpaceSimulation {
    let p = narx.problem();
    let layout = StateSpaceLayout {
        states,
        inputs: p.u.len(),
        outputs: p.y.len(),
        hidden,
        lags: p.nu,
        gain: 1.0,
    };
    StateSpaceSimulation {
        origin: (0..layout.params())
            .map(|_| rng.random_range(-0.1..0.1))
            .collect(),
        layout,
        u: p.u.clone(),
        y: p.y.clone(),
        windows: p.windows.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(backend: &str, particles: usize, speedup: Option<f64>) -> BenchRow {
        BenchRow {
            backend: backend.into(),
            adapter: "x".into(),
            numerics: "exact".into(),
            kernel: None,
            fit: "one-step".into(),
            layers: vec![2, 5, 2],
            particles,
            samples: 60,
            iterations: 1,
            forward_passes_per_s: 1.0,
            seconds_per_iteration: 1.0,
            speedup_over_cpu: speedup,
        }
    }

    #[test]
    fn break_even_is_the_smallest_swarm_where_the_gpu_wins() {
        let rows = [
            row("cpu", 10, None),
            row("gpu", 10, Some(0.5)),
            row("gpu", 100, Some(1.5)),
            row("gpu", 1000, Some(9.0)),
        ];
        assert_eq!(break_even(&rows)[0].particles, Some(100));
        let never = [row("gpu", 10, Some(0.2))];
        assert_eq!(break_even(&never)[0].particles, None);
    }
}
