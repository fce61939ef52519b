//! Neural state-space models (`--model ss`): a linear state-space model with a network beside
//! each of its equations, started from the observable realisation of a least-squares ARX fit,
//! and scored on its simulation error like a NARX network (see `fallback/src/ss_sim.rs` for the
//! equations, the parameter order and the holds).
//!
//! The realisation: with lags n (n past inputs and outputs, delay 1) every output k gets a chain
//! of n states, x_{k,1} = y_k,
//!
//! ```text
//! x_{k,i}(t+1) = Σ_k' a_{k,k',i} x_{k',1}(t) + x_{k,i+1}(t) + Σ_m b_{k,m,i} u_m(t)  (+ c_k for i = 1)
//! ```
//!
//! (x_{k,n+1} ≡ 0), which unrolls to the ARX model
//! y_k(t) = Σ_i [Σ_k' a y_k'(t−i) + Σ_m b u_m(t−i)] + c_k. Each state is then an exact linear function of the past n samples, which is the
//! encoder E; the constant c_k enters the dynamics as the threshold of f's output neuron of
//! state (k, 1). f's and g's output weights start at zero, so the starting model simulates as
//! the ARX model does (tested); their hidden weights start uniform in ±1 from the seed, so the
//! swarm's first moves of the output weights already see distinct neurons.

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::identification::narx::{Arx, Lags, NormalisedSeries, Predictor};
use psonn_fallback::ss_sim::{self, StateSpaceLayout};

/// The structure of a state-space model as `model.json` records it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateSpaceSpec {
    /// States n_x.
    pub states: usize,
    /// Sigmoid neurons of f and of g.
    pub hidden: usize,
}

impl StateSpaceSpec {
    /// Hidden neurons of f and g unless `--hidden` says otherwise.
    pub const DEFAULT_HIDDEN: usize = 10;

    /// The swarm's initial spread around the realisation unless `--init-range` says otherwise:
    /// small, because A's and the encoder's entries move every pole and state at once (±0.05
    /// and ±0.2 simulated the cascaded tanks worse after 2,000 iterations, ±0.003 after 10,000).
    pub const DEFAULT_SPREAD: f32 = 0.01;

    /// The layout of this structure on `inputs` and `outputs` series with the encoder lags of
    /// `lags` (which must be n, n with delay 1: the encoder reads n past inputs and outputs).
    pub fn layout(
        &self,
        lags: &Lags,
        (inputs, outputs): (usize, usize),
        gain: f32,
    ) -> Result<StateSpaceLayout, ConfigError> {
        if lags.inputs != lags.outputs || lags.delay != 1 || lags.inputs == 0 {
            return Err(ConfigError::new(
                "lags",
                format!(
                    "a state-space model's encoder reads n past inputs and outputs: give ⟨lags=N,N⟩ (delay 1), got {},{},{}",
                    lags.inputs, lags.outputs, lags.delay
                ),
            ));
        }
        let least = outputs * lags.inputs;
        if self.states < least {
            return Err(ConfigError::new(
                "states",
                format!(
                    "the ARX realisation the model starts from needs {least} states ({outputs} output(s) × lags {}), got {}",
                    lags.inputs, self.states
                ),
            ));
        }
        if self.hidden == 0 {
            return Err(ConfigError::new("hidden", "must be at least 1"));
        }
        Ok(StateSpaceLayout {
            states: self.states,
            inputs,
            outputs,
            hidden: self.hidden,
            lags: lags.inputs,
            gain,
        })
    }
}

/// The parameters of the model that simulates as `arx` does (its observable realisation, the
/// states past n × outputs at zero), f's and g's hidden weights uniform in ±1 from `seed`.
/// `arx` must be fitted on the regressors of lags n, n, delay 1 (inputs first).
pub fn realise(arx: &Arx, layout: &StateSpaceLayout, seed: u64) -> Vec<f32> {
    let (nx, nu, ny, n) = (layout.states, layout.inputs, layout.outputs, layout.lags);
    let nz = layout.encoder_inputs();
    let theta = |row: usize, k: usize| arx.theta[(row, k)] as f32;
    // Regressor rows: input m lag l at m n + l − 1, output k' lag l at nu n + k' n + l − 1.
    let b_row = |m: usize, l: usize| m * n + l - 1;
    let a_row = |k2: usize, l: usize| nu * n + k2 * n + l - 1;
    let state = |k: usize, i: usize| k * n + i - 1;
    let mut w = vec![0.0f32; layout.params()];
    let (bo, co, eo, fo) = (
        layout.b_offset(),
        layout.c_offset(),
        layout.e_offset(),
        layout.f_offset(),
    );
    for k in 0..ny {
        for i in 1..=n {
            let s = state(k, i);
            for k2 in 0..ny {
                w[s * nx + state(k2, 1)] += theta(a_row(k2, i), k);
            }
            if i < n {
                w[s * nx + state(k, i + 1)] = 1.0;
            }
            for m in 0..nu {
                w[bo + s * nu + m] = theta(b_row(m, i), k);
            }
            // The encoder: x_{k,i}(t0) = Σ_{j ≥ i} [a_j y(t0 + i − 1 − j) + b_j u(…)], lag l = j − i + 1.
            let row = eo + s * (nz + 1);
            for l in 1..=n + 1 - i {
                let j = l + i - 1;
                for m in 0..nu {
                    w[row + b_row(m, l)] = theta(b_row(m, j), k);
                }
                for k2 in 0..ny {
                    w[row + a_row(k2, l)] = theta(a_row(k2, j), k);
                }
            }
            if i == 1 {
                w[row + nz] = theta(nz, k);
            }
        }
        w[co + k * nx + state(k, 1)] = 1.0;
    }
    // f's and g's hidden layers from the seed; their output neurons at zero but f's threshold
    // of x_{k,1}, which carries the ARX constant into the dynamics (d = Σ w h − θ).
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5353_5f69_6e69_7400);
    let (f, g) = (layout.f_layout(), layout.g_layout());
    for (off, net) in [(fo, &f), (layout.g_offset(), &g)] {
        let hidden = net.layer_offset(1);
        for p in &mut w[off..off + hidden] {
            *p = rng.random_range(-1.0..1.0);
        }
    }
    let f_out = fo + f.layer_offset(1);
    for k in 0..ny {
        w[f_out + state(k, 1) * (layout.hidden + 1) + layout.hidden] = -theta(nz, k);
    }
    w
}

/// A state-space model as a predictor: one step from the encoded regressor, free runs through
/// its own states.
pub struct StateSpacePredictor<'a> {
    /// Its layout.
    pub layout: &'a StateSpaceLayout,
    /// Its parameters.
    pub weights: &'a [f32],
}

impl Predictor for StateSpacePredictor<'_> {
    fn predict(&self, phi: &[f32]) -> Vec<f64> {
        ss_sim::predict_from(self.layout, self.weights, phi)
            .into_iter()
            .map(f64::from)
            .collect()
    }

    fn free_run(&self, series: NormalisedSeries<'_>, start: usize) -> Option<Vec<Vec<f64>>> {
        let (u, y) = series();
        let len = y.first().map_or(0, Vec::len);
        let window = [start as u32, len.saturating_sub(start) as u32];
        let held = ss_sim::simulate(self.layout, self.weights, (&u, &y), &[window]);
        Some(
            held.into_iter()
                .map(|row| row.into_iter().map(f64::from).collect())
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identification::narx::Arx;

    /// A second-order ARX system driven by a smooth input, its series normalised-looking.
    fn series(len: usize) -> (Vec<f32>, Vec<f32>) {
        let u: Vec<f32> = (0..len)
            .map(|t| 0.5 + 0.4 * ((t as f32 * 0.07).sin() * (t as f32 * 0.013).cos()))
            .collect();
        let mut y = vec![0.3f32; len];
        for t in 2..len {
            y[t] = 1.2 * y[t - 1] - 0.5 * y[t - 2] + 0.2 * u[t - 1] + 0.05 * u[t - 2] + 0.02;
        }
        (u, y)
    }

    /// The regressors of lags 2, 2 (delay 1) and targets from step 2.
    fn regressors(u: &[f32], y: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let (mut x, mut t) = (Vec::new(), Vec::new());
        for k in 2..y.len() {
            x.extend([u[k - 1], u[k - 2], y[k - 1], y[k - 2]]);
            t.push(y[k]);
        }
        (x, t)
    }

    /// The realisation of `arx` (lags 2, 2, delay 1) as a model of `(states, hidden)` over
    /// `(inputs, outputs)` series, its hidden weights drawn from `seed`.
    fn realised_lags_2_2(
        arx: &Arx,
        (states, hidden): (usize, usize),
        io: (usize, usize),
        seed: u64,
    ) -> (StateSpaceLayout, Vec<f32>) {
        let lags = Lags {
            inputs: 2,
            outputs: 2,
            delay: 1,
        };
        let layout = StateSpaceSpec { states, hidden }
            .layout(&lags, io, 1.0)
            .unwrap();
        let w = realise(arx, &layout, seed);
        (layout, w)
    }

    #[test]
    fn the_realised_arx_model_simulates_as_the_arx_model_does() {
        let (u, y) = series(300);
        // A slightly perturbed record, so the fit is not the generating system itself.
        let noisy: Vec<f32> = y
            .iter()
            .enumerate()
            .map(|(t, v)| v + 0.003 * ((t as f32) * 1.7).sin())
            .collect();
        let (x, t) = regressors(&u, &noisy);
        let arx = Arx::fit(&x, &t, 4, 1).unwrap();
        let (layout, w) = realised_lags_2_2(&arx, (3, 4), (1, 1), 7);
        let model = StateSpacePredictor {
            layout: &layout,
            weights: &w,
        };
        let series = || (vec![u.clone()], vec![noisy.clone()]);
        let free = model.free_run(&series, 2).unwrap();
        // ARX's own free run from the same measured start, in f64.
        let mut sim: Vec<f64> = noisy.iter().map(|&v| v as f64).collect();
        let mut worst = 0.0f64;
        for k in 2..u.len() {
            let phi = [u[k - 1], u[k - 2], sim[k - 1] as f32, sim[k - 2] as f32];
            sim[k] = arx.predict(&phi)[0];
            worst = worst.max((free[k - 2][0] - sim[k]).abs());
        }
        assert!(worst < 1e-4, "worst gap {worst}");
        // One step from a regressor is ARX's one-step prediction.
        let phi = &x[40..44];
        assert!((model.predict(phi)[0] - arx.predict(phi)[0]).abs() < 1e-5);
    }

    #[test]
    fn the_realisation_of_a_two_input_two_output_arx_model_simulates_as_it_does() {
        // Two inputs, two coupled outputs, lags 2, 2: regressors u1(t−1), u1(t−2), u2(…),
        // y1(t−1), y1(t−2), y2(…), as the NARX regressors are ordered.
        let n = 260;
        let u: Vec<Vec<f32>> = (0..2)
            .map(|m| {
                (0..n)
                    .map(|t| 0.5 + 0.4 * ((t as f32 * (0.05 + 0.04 * m as f32)).sin()))
                    .collect()
            })
            .collect();
        let mut y = vec![vec![0.2f32; n], vec![0.4f32; n]];
        for t in 2..n {
            let (a, b) = (y[0][t - 1], y[1][t - 1]);
            y[0][t] = 0.9 * a - 0.3 * y[0][t - 2] + 0.1 * b + 0.2 * u[0][t - 1] + 0.01;
            y[1][t] =
                0.2 * a + 0.6 * b - 0.1 * y[1][t - 2] + 0.15 * u[1][t - 2] + 0.05 * u[0][t - 1];
            // A little noise so the fit is not the generating system.
            y[0][t] += 0.002 * ((t as f32) * 2.3).sin();
            y[1][t] += 0.002 * ((t as f32) * 1.1).cos();
        }
        let regressors = |series: &[Vec<f32>], t: usize| -> Vec<f32> {
            let mut phi = Vec::new();
            for s in &u {
                phi.extend([s[t - 1], s[t - 2]]);
            }
            for s in series {
                phi.extend([s[t - 1], s[t - 2]]);
            }
            phi
        };
        let (mut x, mut targets) = (Vec::new(), Vec::new());
        for t in 2..n {
            x.extend(regressors(&y, t));
            targets.extend([y[0][t], y[1][t]]);
        }
        let arx = Arx::fit(&x, &targets, 8, 2).unwrap();
        let (layout, w) = realised_lags_2_2(&arx, (4, 3), (2, 2), 3);
        let model = StateSpacePredictor {
            layout: &layout,
            weights: &w,
        };
        let series = || (u.clone(), y.clone());
        let free = model.free_run(&series, 2).unwrap();
        let mut sim: Vec<Vec<f32>> = y.clone();
        let mut worst = 0.0f64;
        for t in 2..n {
            let next = arx.predict(&regressors(&sim, t));
            for k in 0..2 {
                sim[k][t] = next[k] as f32;
                worst = worst.max((free[t - 2][k] - next[k]).abs());
            }
        }
        assert!(worst < 1e-4, "worst gap {worst}");
    }

    #[test]
    fn an_encoder_that_reads_unequal_lags_is_refused_naming_the_flag() {
        let spec = StateSpaceSpec {
            states: 3,
            hidden: 4,
        };
        let lags = Lags {
            inputs: 3,
            outputs: 2,
            delay: 1,
        };
        let e = spec.layout(&lags, (1, 1), 1.0).unwrap_err().to_string();
        assert!(e.contains("--lags N,N"), "{e}");
        let e = StateSpaceSpec { states: 1, ..spec }
            .layout(&Lags { inputs: 2, ..lags }, (1, 1), 1.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("needs 2 states"), "{e}");
    }
}
