//! The simulation (free-run) error of a NARX network: the model fed its own past outputs, as it
//! runs when it stands in for the plant. Multiple shooting: the training part of the record is
//! cut into windows of `horizon` steps (abutting, the last one shorter; no horizon: one window
//! per contiguous training segment), each started from the measured outputs before it, so no
//! window crosses from training into test rows. Fitness = ½ Σ (simulated − measured)² over every
//! window step and output, on the normalised scale, like E_T.
//!
//! A simulated output is clamped to [`BAND`] (a NaN to its top) before it is fed back, so a
//! diverging particle keeps a large finite fitness and the same bits on every thread count. The
//! backends evaluate it as a [`NarxSimulation`]: `shaders/narx_sim.wgsl` on a GPU, its twin in
//! `fallback/src/narx_sim.rs` on the CPU.

use serde::Serialize;

use crate::data::Column;
use crate::error::ConfigError;
use crate::identification::narx::Lags;
use crate::net::MlpLayout;
use psonn_fallback::narx_sim::NarxSimulation;

/// What the network is fitted on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(tag = "mode", rename_all = "kebab-case")]
pub enum Fit {
    /// One-step-ahead error: measured past outputs in the regressors (E_T of the lagged table).
    #[default]
    OneStep,
    /// Simulation error over windows of `horizon` steps (none: whole training segments).
    Simulation {
        /// Steps per window.
        horizon: Option<usize>,
    },
}

impl Fit {
    /// Whether the fit is of a simulation (free-run) error.
    pub fn is_simulation(&self) -> bool {
        matches!(self, Self::Simulation { .. })
    }

    /// Parses `one-step` or `simulation`, with `horizon` for the latter.
    pub fn parse(text: &str, horizon: Option<usize>) -> Result<Self, ConfigError> {
        match (text, horizon) {
            ("one-step", None) => Ok(Self::OneStep),
            ("one-step", Some(_)) => Err(ConfigError::new(
                "horizon",
                "a horizon is for ⟨fit=simulation⟩",
            )),
            ("simulation", Some(0)) => Err(ConfigError::new("horizon", "must be at least 1 step")),
            ("simulation", h) => Ok(Self::Simulation { horizon: h }),
            (other, _) => Err(ConfigError::new(
                "fit",
                format!("expected one-step or simulation, got '{other}'"),
            )),
        }
    }
}

pub use psonn_fallback::narx_sim::BAND;

/// One window: simulated from time `start` for `len` steps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    /// First simulated time step (a row of the original series).
    pub start: usize,
    /// Steps.
    pub len: usize,
}

/// The windows over the rows where `train[t]` holds, from `first` (the first row with every lag
/// available): contiguous segments, each cut every `horizon` steps.
pub fn windows(train: &[bool], first: usize, horizon: Option<usize>) -> Vec<Window> {
    let mut out = Vec::new();
    let mut t = first;
    while t < train.len() {
        if !train[t] {
            t += 1;
            continue;
        }
        let start = t;
        while t < train.len() && train[t] {
            t += 1;
        }
        let step = horizon.unwrap_or(t - start).max(1);
        let mut s = start;
        while s < t {
            let len = step.min(t - s);
            out.push(Window { start: s, len });
            s += len;
        }
    }
    out
}

/// The simulation error of every particle of a NARX network on one record: the builder of the
/// backends' [`NarxSimulation`] (normalised series, windows, warm-start origin).
pub struct SimulationObjective {
    problem: NarxSimulation,
}

impl SimulationObjective {
    /// The objective of `layout` on the series `u` (inputs) and `y` (outputs) in physical units,
    /// normalised by the ranges of `inputs` (one per base input column) and `outputs`, over
    /// `windows`.
    pub fn new(
        layout: &MlpLayout,
        lags: Lags,
        (u, inputs): (&[&[f64]], &[Column]),
        (y, outputs): (&[&[f64]], &[Column]),
        windows: Vec<Window>,
    ) -> Self {
        let norm = |series: &[&[f64]], cols: &[Column]| -> Vec<Vec<f32>> {
            series
                .iter()
                .zip(cols)
                .map(|(s, c)| s.iter().map(|&v| c.range.normalise(v) as f32).collect())
                .collect()
        };
        Self {
            problem: NarxSimulation {
                layout: layout.clone(),
                nu: lags.inputs,
                ny: lags.outputs,
                delay: lags.delay,
                u: norm(u, inputs),
                y: norm(y, outputs),
                windows: windows
                    .iter()
                    .map(|w| [w.start as u32, w.len as u32])
                    .collect(),
                origin: vec![0.0; layout.params()],
                linear: false,
            },
        }
    }

    /// The same objective with particles as offsets from `origin` (a trained model's weights):
    /// the swarm's initial range is then a spread around the model.
    pub fn around(self, origin: Vec<f32>) -> Self {
        Self {
            problem: NarxSimulation {
                origin,
                ..self.problem
            },
        }
    }

    /// The same objective with a linear path beside the network, the swarm's positions offsets
    /// from `origin` (network weights, then per output a coefficient a regressor).
    pub fn with_linear_path(self, origin: Vec<f32>) -> Self {
        Self {
            problem: NarxSimulation {
                origin,
                linear: true,
                ..self.problem
            },
        }
    }

    /// The network weights of a particle's `position`: origin + position.
    pub fn weights_of(&self, position: &[f32]) -> Vec<f32> {
        self.problem
            .origin
            .iter()
            .zip(position)
            .map(|(o, x)| o + x)
            .collect()
    }

    /// Simulated steps per evaluation of one particle.
    pub fn steps(&self) -> usize {
        self.problem.steps()
    }

    /// What the backends evaluate.
    pub fn problem(&self) -> &NarxSimulation {
        &self.problem
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::normalise::Range;
    use crate::net::OutputActivation;
    use psonn_fallback::det_math::sigmoid;

    /// The scalar reference: one particle at a time, the arithmetic every lane of
    /// [`SimulationObjective::error_lanes`] repeats.
    impl SimulationObjective {
        /// ½ Σ squared simulation error of one particle's `weights`.
        pub fn error(&self, weights: &[f32], scratch: &mut Scratch) -> f32 {
            let p = &self.problem;
            let n_out = p.y.len();
            let mut total = 0.0f32;
            for &[start, len] in &p.windows {
                let w = Window {
                    start: start as usize,
                    len: len as usize,
                };
                // The simulated outputs of this window; before it, the measured ones.
                for k in 0..n_out {
                    scratch.sim[k].clear();
                }
                for t in w.start..w.start + w.len {
                    scratch.phi.clear();
                    for series in &p.u {
                        for j in 0..p.nu {
                            scratch.phi.push(series[t - p.delay - j]);
                        }
                    }
                    for k in 0..n_out {
                        for lag in 1..=p.ny {
                            let back = t - lag;
                            scratch.phi.push(if back >= w.start {
                                scratch.sim[k][back - w.start]
                            } else {
                                p.y[k][back]
                            });
                        }
                    }
                    forward(&p.layout, weights, scratch);
                    for k in 0..n_out {
                        let d = scratch.out[k];
                        let held = if d.is_nan() {
                            BAND.1
                        } else {
                            d.clamp(BAND.0, BAND.1)
                        };
                        let e = held - p.y[k][t];
                        total += e * e;
                        scratch.sim[k].push(held);
                    }
                }
            }
            0.5 * total
        }

        /// Working memory for [`SimulationObjective::error`].
        pub fn scratch(&self) -> Scratch {
            let p = &self.problem;
            Scratch {
                phi: Vec::with_capacity(p.layout.inputs()),
                acts: p.layout.layers.iter().map(|&n| vec![0.0; n]).collect(),
                out: vec![0.0; p.layout.outputs()],
                sim: vec![Vec::new(); p.y.len()],
            }
        }
    }

    /// Working memory of one evaluation.
    pub struct Scratch {
        phi: Vec<f32>,
        acts: Vec<Vec<f32>>,
        out: Vec<f32>,
        sim: Vec<Vec<f32>>,
    }

    /// One forward pass of `scratch.phi` in f32 (eq. 3 hidden, eq. 4 or sigmoid output, exact
    /// arithmetic: no fused products).
    fn forward(layout: &MlpLayout, weights: &[f32], s: &mut Scratch) {
        let last = layout.layers.len() - 1;
        s.acts[0].copy_from_slice(&s.phi);
        for l in 0..last {
            let (n_in, n_out) = (layout.layers[l], layout.layers[l + 1]);
            let off = layout.layer_offset(l);
            let sigmoid_layer = l + 1 < last || layout.output == OutputActivation::Sigmoid;
            let (before, after) = s.acts.split_at_mut(l + 1);
            for (j, o) in after[0].iter_mut().enumerate().take(n_out) {
                let row = &weights[off + j * (n_in + 1)..off + (j + 1) * (n_in + 1)];
                let mut net = 0.0f32;
                for (w, a) in row[..n_in].iter().zip(&before[l]) {
                    net += w * a;
                }
                net -= row[n_in];
                *o = if sigmoid_layer {
                    sigmoid::<false>(layout.gain, net)
                } else {
                    net
                };
            }
        }
        s.out.copy_from_slice(&s.acts[last]);
    }

    #[test]
    fn windows_stay_inside_training_segments_and_are_cut_at_the_horizon() {
        let train = [
            false, false, true, true, true, true, true, false, false, true, true, true,
        ];
        assert_eq!(
            windows(&train, 3, Some(2)),
            vec![
                Window { start: 3, len: 2 },
                Window { start: 5, len: 2 },
                Window { start: 9, len: 2 },
                Window { start: 11, len: 1 },
            ]
        );
        assert_eq!(
            windows(&train, 0, None),
            vec![Window { start: 2, len: 5 }, Window { start: 9, len: 3 }]
        );
    }

    fn column(name: &str) -> Column {
        Column {
            name: name.into(),
            range: Range { min: 0.0, max: 1.0 },
        }
    }

    fn objective(weights_scale: f32) -> (SimulationObjective, Vec<f32>) {
        let layout = crate::net::layout(&[2, 3, 1], 1.0, OutputActivation::Linear).unwrap();
        let u: Vec<f64> = (0..40)
            .map(|t| (t as f64 * 0.3).sin() * 0.5 + 0.5)
            .collect();
        let mut y = vec![0.5; 40];
        for t in 1..40 {
            y[t] = 0.6 * y[t - 1] + 0.4 * u[t - 1];
        }
        let lags = Lags::parse("1,1").unwrap();
        let train: Vec<bool> = (0..40).map(|t| t < 30).collect();
        let sim = SimulationObjective::new(
            &layout,
            lags,
            (&[&u], &[column("u")]),
            (&[&y], &[column("y")]),
            windows(&train, lags.start(), Some(10)),
        );
        let w: Vec<f32> = (0..layout.params())
            .map(|i| weights_scale * (((i * 7 % 5) as f32) - 2.0))
            .collect();
        (sim, w)
    }

    #[test]
    fn particles_side_by_side_give_each_particle_its_own_bits() {
        use psonn_fallback::Objective as _;
        let (sim, _) = objective(0.0);
        let dims = sim.problem().dims();
        // 19 particles: one full group of lanes and a partial one.
        let positions: Vec<f32> = (0..19 * dims)
            .map(|i| ((i * 7919 % 1013) as f32 / 1013.0 - 0.5) * 3.0)
            .collect();
        let mut fitness = vec![0.0; 19];
        sim.problem().evaluate(&positions, &mut fitness);
        let mut scratch = sim.scratch();
        for (p, f) in positions.chunks_exact(dims).zip(&fitness) {
            assert_eq!(sim.error(p, &mut scratch).to_bits(), f.to_bits());
        }
    }

    #[test]
    fn a_diverging_model_keeps_a_large_finite_fitness() {
        let (sim, w) = objective(1e30);
        let e = sim.error(&w, &mut sim.scratch());
        assert!(e.is_finite() && e > 1.0, "{e}");
    }

    #[test]
    fn the_error_is_half_the_sum_of_squares_over_every_window_step() {
        let (sim, w) = objective(0.0);
        // Zero weights: every simulated output is 0, so the error is ½ Σ y² over the windows.
        let p = sim.problem();
        let expected: f64 = p
            .windows
            .iter()
            .flat_map(|&[start, len]| start as usize..(start + len) as usize)
            .map(|t| (p.y[0][t] as f64).powi(2))
            .sum::<f64>()
            * 0.5;
        let e = sim.error(&w, &mut sim.scratch());
        assert!(
            (e as f64 - expected).abs() < 1e-5 * expected,
            "{e} vs {expected}"
        );
        assert_eq!(sim.steps(), 29);
    }
}
