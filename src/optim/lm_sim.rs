//! LM on the simulation error (`--method lm --fit simulation`): Levenberg–Marquardt on
//! E = ½ Σ (ŷ − y)² of the free run over the same windows as the swarm's simulation objective,
//! the approach of MATLAB's `nlarx` with `Focus = simulation`. The Jacobian of the simulated
//! outputs is formed by forward sensitivities through the recurrence (a NARX network's here, a
//! state-space model's in [`super::lm_ss`]): for a NARX network
//! dŷ(t)/dw = ∂N/∂w + Σ ∂N/∂ŷ(t−j) · dŷ(t−j)/dw over the fed-back outputs, zero where a
//! window's regressor is a measured output, and zero through an output held at [`BAND`]'s edge
//! (the clamp's derivative). All in f64; each epoch tries (JᵀJ + μI) δ = −Jᵀe with trainlm's
//! schedule, and a step whose simulation error is not lower (a diverging one included: the
//! clamp keeps it finite) is refused and μ raised.

use std::ops::Range;

use nalgebra::{DMatrix, DVector};

use super::descent::{Descent, Epoch, Halt};
use super::lm::{damped_step, LmConfig};
use crate::net::OutputActivation;
use psonn_fallback::narx_sim::{NarxSimulation, BAND};

/// A model's free run over its problem's windows, as LM needs it.
pub trait Simulated {
    /// Simulates `weights` (every parameter, f64); with `jacobian`, forms the normal equations
    /// (and with `keep`, in tests, keeps every row).
    fn run(&self, weights: &[f64], jacobian: bool, keep: bool) -> Run;

    /// Simulated steps of one run (the gradient threshold is per step).
    fn simulated_steps(&self) -> usize;

    /// The parameters a weight decay pulls toward their start (the model's nonlinear part).
    fn nonlinear(&self) -> Range<usize>;
}

/// The free run of one set of weights: the error and, when asked, the normal equations.
pub struct Run {
    /// ½ Σ e².
    pub error: f64,
    /// JᵀJ and Jᵀe over every window step and output (with sensitivities only).
    pub normal: Option<(DMatrix<f64>, DVector<f64>)>,
    /// Each (step, output)'s held output and Jacobian row, in order (the tests' check).
    #[cfg(test)]
    pub rows: Vec<(f64, Vec<f64>)>,
}

/// σ(λz) and its derivative in z.
pub(super) fn sigmoid(gain: f64, z: f64) -> (f64, f64) {
    let s = 1.0 / (1.0 + (-gain * z).exp());
    (s, gain * s * (1.0 - s))
}

/// A simulated output held in [`BAND`] (a NaN at its top), and whether the hold cut its
/// derivative.
pub(super) fn held_output(d: f64) -> (f64, bool) {
    let (lo, hi) = (BAND.0 as f64, BAND.1 as f64);
    if d.is_nan() {
        (hi, true)
    } else {
        (d.clamp(lo, hi), d < lo || d > hi)
    }
}

/// The error and the normal equations of a run, summed row by row: Jᵀ J is formed from blocks
/// of rows by one matrix product each (a record of 10⁵ steps forms it in a fraction of the time
/// a rank-one update per row takes).
pub(super) struct Normal {
    error: f64,
    jacobian: bool,
    block: DMatrix<f64>,
    residuals: Vec<f64>,
    filled: usize,
    jtj: DMatrix<f64>,
    jte: DVector<f64>,
    #[cfg(test)]
    rows: Vec<(f64, Vec<f64>)>,
    #[cfg(test)]
    keep: bool,
}

impl Normal {
    /// Rows buffered before a product.
    const BLOCK: usize = 64;

    /// An empty sum over `params` parameters; with `jacobian` false only the error is summed.
    pub(super) fn new(params: usize, jacobian: bool, keep: bool) -> Self {
        let p = if jacobian { params } else { 0 };
        #[cfg(not(test))]
        let _ = keep;
        Self {
            error: 0.0,
            jacobian,
            block: DMatrix::zeros(if jacobian { Self::BLOCK } else { 0 }, p),
            residuals: vec![0.0; if jacobian { Self::BLOCK } else { 0 }],
            filled: 0,
            jtj: DMatrix::zeros(p, p),
            jte: DVector::zeros(p),
            #[cfg(test)]
            rows: Vec::new(),
            #[cfg(test)]
            keep,
        }
    }

    /// Adds the error e of one held output (½ e²) and, with a Jacobian, its row dŷ/dw.
    pub(super) fn add(&mut self, held: f64, e: f64, row: &[f64]) {
        self.error += 0.5 * e * e;
        #[cfg(test)]
        if self.keep {
            self.rows.push((held, row.to_vec()));
        }
        #[cfg(not(test))]
        let _ = held;
        if !self.jacobian {
            return;
        }
        self.block.row_mut(self.filled).copy_from_slice(row);
        self.residuals[self.filled] = e;
        self.filled += 1;
        if self.filled == Self::BLOCK {
            self.flush();
        }
    }

    fn flush(&mut self) {
        let rows = self.block.rows(0, self.filled);
        let e = DVector::from_column_slice(&self.residuals[..self.filled]);
        self.jtj += rows.transpose() * rows;
        self.jte += rows.transpose() * e;
        self.filled = 0;
    }

    /// The run's error and normal equations.
    pub(super) fn finish(mut self) -> Run {
        if self.filled > 0 {
            self.flush();
        }
        Run {
            error: self.error,
            normal: self.jacobian.then_some((self.jtj, self.jte)),
            #[cfg(test)]
            rows: self.rows,
        }
    }
}

impl Simulated for NarxSimulation {
    fn run(&self, weights: &[f64], jacobian: bool, keep: bool) -> Run {
        simulate(self, weights, jacobian, keep)
    }

    fn simulated_steps(&self) -> usize {
        self.steps()
    }

    /// The network's weights (a linear path beside it is not decayed).
    fn nonlinear(&self) -> Range<usize> {
        0..self.layout.params()
    }
}

/// Simulates `p` with `weights` over its windows; with `jacobian`, accumulates JᵀJ and Jᵀe (and
/// with `keep`, keeps every row).
fn simulate(p: &NarxSimulation, weights: &[f64], jacobian: bool, keep: bool) -> Run {
    let layout = &p.layout;
    let (n_out, params) = (p.y.len(), layout.params());
    let last = layout.layers.len() - 1;
    let gain = layout.gain as f64;
    let output_sigmoid = layout.output == OutputActivation::Sigmoid;
    // Activations and their derivatives σ' per layer.
    let mut acts: Vec<Vec<f64>> = layout.layers.iter().map(|&n| vec![0.0; n]).collect();
    let mut slopes: Vec<Vec<f64>> = layout.layers.iter().map(|&n| vec![0.0; n]).collect();
    let mut deltas: Vec<Vec<f64>> = layout.layers.iter().map(|&n| vec![0.0; n]).collect();
    let mut normal = Normal::new(params, jacobian, keep);
    // Per output: the held simulated outputs of the window and their sensitivities.
    let mut sim: Vec<Vec<f64>> = vec![Vec::new(); n_out];
    let mut sens: Vec<Vec<Vec<f64>>> = vec![Vec::new(); n_out];
    let mut dw = vec![0.0; params];
    let mut dx = vec![0.0; layout.layers[0]];
    for &[start, len] in &p.windows {
        let (start, len) = (start as usize, len as usize);
        sim.iter_mut().for_each(Vec::clear);
        sens.iter_mut().for_each(Vec::clear);
        for t in start..start + len {
            // Regressors: past inputs, then each output's past values (simulated in the window).
            let mut r = 0;
            for series in &p.u {
                for j in 0..p.nu {
                    acts[0][r] = series[t - p.delay - j] as f64;
                    r += 1;
                }
            }
            // (regressor, output, step in window) of each fed-back simulated output.
            let mut fed: Vec<(usize, usize, usize)> = Vec::new();
            for (o, measured) in p.y.iter().enumerate() {
                for lag in 1..=p.ny {
                    let back = t - lag;
                    acts[0][r] = if back >= start {
                        fed.push((r, o, back - start));
                        sim[o][back - start]
                    } else {
                        measured[back] as f64
                    };
                    r += 1;
                }
            }
            for l in 0..last {
                let (n_in, n_next) = (layout.layers[l], layout.layers[l + 1]);
                let off = layout.layer_offset(l);
                let sigmoid_layer = l + 1 < last || output_sigmoid;
                let (before, after) = acts.split_at_mut(l + 1);
                for j in 0..n_next {
                    let row = &weights[off + j * (n_in + 1)..off + (j + 1) * (n_in + 1)];
                    let z: f64 = row[..n_in]
                        .iter()
                        .zip(&before[l])
                        .map(|(w, a)| w * a)
                        .sum::<f64>()
                        - row[n_in];
                    let (a, slope) = if sigmoid_layer {
                        sigmoid(gain, z)
                    } else {
                        (z, 1.0)
                    };
                    after[0][j] = a;
                    slopes[l + 1][j] = slope;
                }
            }
            for k in 0..n_out {
                let (held, clamped) = held_output(acts[last][k]);
                let e = held - p.y[k][t] as f64;
                sim[k].push(held);
                if !jacobian {
                    normal.add(held, e, &[]);
                    continue;
                }
                // ∂out_k/∂w and ∂out_k/∂x by back-propagation from output k.
                let mut total = vec![0.0; params];
                if !clamped {
                    deltas[last].iter_mut().for_each(|v| *v = 0.0);
                    deltas[last][k] = slopes[last][k];
                    for l in (0..last).rev() {
                        let (n_in, n_next) = (layout.layers[l], layout.layers[l + 1]);
                        let off = layout.layer_offset(l);
                        for v in deltas[l].iter_mut() {
                            *v = 0.0;
                        }
                        for j in 0..n_next {
                            let dj = deltas[l + 1][j];
                            let row = off + j * (n_in + 1);
                            for i in 0..n_in {
                                dw[row + i] = dj * acts[l][i];
                                deltas[l][i] += weights[row + i] * dj;
                            }
                            dw[row + n_in] = -dj;
                        }
                        if l > 0 {
                            for (v, s) in deltas[l].iter_mut().zip(&slopes[l]) {
                                *v *= s;
                            }
                        }
                    }
                    dx.copy_from_slice(&deltas[0]);
                    total.copy_from_slice(&dw);
                    // Through the fed-back outputs: Σ ∂out/∂x_r · dŷ_o(back)/dw.
                    for &(reg, o, step) in &fed {
                        let g = dx[reg];
                        if g != 0.0 {
                            for (t_i, s) in total.iter_mut().zip(&sens[o][step]) {
                                *t_i += g * s;
                            }
                        }
                    }
                }
                normal.add(held, e, &total);
                sens[k].push(total);
            }
        }
    }
    normal.finish()
}

/// The weight decay's term ½ α N ‖w − w₀‖² over `part` (`decay` = α N).
fn penalty(decay: f64, part: Range<usize>, w: &[f64], start: &[f64]) -> f64 {
    if decay == 0.0 {
        return 0.0;
    }
    0.5 * decay * part.map(|i| (w[i] - start[i]).powi(2)).sum::<f64>()
}

/// LM on a model's simulation error (a NARX network's, a state-space model's).
pub struct LmSimulation<'a, P: Simulated> {
    problem: &'a P,
    weights: Vec<f64>,
    /// The start w₀ a weight decay pulls the nonlinear part toward.
    start: Vec<f64>,
    cfg: LmConfig,
    mu: f64,
    error: f64,
    epoch: u32,
    evaluations: u64,
}

impl<'a, P: Simulated> LmSimulation<'a, P> {
    /// LM from `init` (every parameter, particle order) on `problem`'s windows.
    pub fn new(problem: &'a P, init: &[f32], cfg: &LmConfig) -> Self {
        let weights: Vec<f64> = init.iter().map(|&w| w as f64).collect();
        let error = problem.run(&weights, false, false).error;
        Self {
            problem,
            start: weights.clone(),
            weights,
            cfg: cfg.clone(),
            mu: cfg.mu,
            error,
            epoch: 0,
            evaluations: 1,
        }
    }
}

impl<P: Simulated> Descent for LmSimulation<'_, P> {
    fn error(&self) -> f64 {
        self.error
    }

    fn epoch(&mut self) -> Epoch {
        self.epoch += 1;
        let epoch = self.epoch;
        let Some((mut jtj, mut jte)) = self.problem.run(&self.weights, true, false).normal else {
            return Epoch::halted(Halt::MuCeiling { epoch, mu: self.mu });
        };
        self.evaluations += 1;
        let steps = self.problem.simulated_steps().max(1) as f64;
        // The decay's term ½ α N ‖w − w₀‖² adds α N to JᵀJ's diagonal and α N (w − w₀) to
        // the gradient Jᵀe over the nonlinear part.
        let decay = self.cfg.weight_decay * steps;
        if decay > 0.0 {
            for i in self.problem.nonlinear() {
                jtj[(i, i)] += decay;
                jte[i] += decay * (self.weights[i] - self.start[i]);
            }
        }
        let norm = jte.norm() / steps;
        if norm < self.cfg.min_gradient {
            return Epoch::halted(Halt::SmallGradient { epoch, norm });
        }
        let (problem, weights, start) = (self.problem, &self.weights, &self.start);
        let mut accepted = None;
        // A step that diverges (or does not lower the error) is refused.
        let error = damped_step(
            (&jtj, &jte),
            &mut self.mu,
            self.cfg.mu_max,
            self.error,
            &mut self.evaluations,
            |delta| {
                let trial: Vec<f64> = weights
                    .iter()
                    .zip(delta.iter())
                    .map(|(w, d)| w + d)
                    .collect();
                let e = problem.run(&trial, false, false).error
                    + penalty(decay, problem.nonlinear(), &trial, start);
                accepted = Some(trial);
                e
            },
        );
        match (error, accepted) {
            (Some(e), Some(trial)) => {
                self.weights = trial;
                self.error = e;
                Epoch::reached(e, self.cfg.target_error, epoch)
            }
            _ => Epoch::halted(Halt::MuCeiling { epoch, mu: self.mu }),
        }
    }

    fn weights(&self) -> Vec<f32> {
        self.weights.iter().map(|&w| w as f32).collect()
    }

    fn evaluations(&self) -> u64 {
        self.evaluations
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::net::{self, OutputActivation};

    /// A 2-input, 1-output NARX problem (n_u = 2, n_y = 2, delay 1) on a deterministic series,
    /// two windows, and weights small enough that no output reaches the band's edge.
    fn problem(output: OutputActivation) -> (NarxSimulation, Vec<f64>) {
        let layout = net::layout(&[4, 3, 1], 1.0, output).unwrap();
        let n = 60;
        let u: Vec<f32> = (0..n).map(|t| 0.5 + 0.4 * (t as f32 * 0.3).sin()).collect();
        let mut y = vec![0.3f32; n];
        for t in 2..n {
            y[t] = 0.5 * y[t - 1] - 0.1 * y[t - 2] + 0.4 * u[t - 1] * u[t - 1];
        }
        let p = NarxSimulation {
            layout: layout.clone(),
            nu: 2,
            ny: 2,
            delay: 1,
            u: vec![u],
            y: vec![y],
            windows: vec![[3, 25], [30, 30]],
            origin: vec![0.0; layout.params()],
            linear: false,
        };
        let w = (0..layout.params())
            .map(|i| 0.3 * ((i as f64 * 1.7).sin()))
            .collect();
        (p, w)
    }

    /// Checks every kept Jacobian row of a run of `w` (`rows(weights, jacobian)`) against
    /// central differences of its held outputs, to 1e-6 relative.
    pub(crate) fn assert_rows_match_finite_differences(
        rows: impl Fn(&[f64], bool) -> Vec<(f64, Vec<f64>)>,
        w: &[f64],
        label: &str,
    ) {
        let exact = rows(w, true);
        let h = 1e-6;
        for i in 0..w.len() {
            let at = |d: f64| {
                let mut v = w.to_vec();
                v[i] += d;
                rows(&v, false)
            };
            let (up, down) = (at(h), at(-h));
            for (s, ((row, (hu, _)), (hd, _))) in exact.iter().zip(&up).zip(&down).enumerate() {
                let numeric = (hu - hd) / (2.0 * h);
                let analytic = row.1[i];
                assert!(
                    (numeric - analytic).abs() <= 1e-6 * analytic.abs().max(1.0),
                    "{label}step {s}, parameter {i}: {analytic} against {numeric}"
                );
            }
        }
    }

    #[test]
    fn the_sensitivity_jacobian_equals_finite_differences() {
        for output in [OutputActivation::Linear, OutputActivation::Sigmoid] {
            let (p, w) = problem(output);
            let rows = |v: &[f64], jacobian: bool| simulate(&p, v, jacobian, true).rows;
            assert_rows_match_finite_differences(rows, &w, &format!("{output:?}: "));
        }
    }

    /// Checks that the f64 error of `w` on `p` is its CPU twin's f32 error, to 1e-5 relative.
    pub(crate) fn assert_error_is_the_twins<P: Simulated + psonn_fallback::Objective>(
        p: &P,
        w: &[f64],
    ) {
        let f32s: Vec<f32> = w.iter().map(|&v| v as f32).collect();
        let mut twin = [0.0f32];
        p.evaluate(&f32s, &mut twin);
        let rounded: Vec<f64> = f32s.iter().map(|&v| v as f64).collect();
        let ours = p.run(&rounded, false, false);
        let rel = (ours.error - twin[0] as f64).abs() / ours.error;
        assert!(rel < 1e-5, "{} against {}", ours.error, twin[0]);
    }

    /// The error before and after each of up to `epochs` epochs of `lm` (until it halts).
    fn errors_of(lm: &mut impl Descent, epochs: u32) -> Vec<f64> {
        let mut history = vec![lm.error()];
        for _ in 0..epochs {
            let e = lm.epoch();
            history.extend(e.e_t);
            if e.halt.is_some() {
                break;
            }
        }
        history
    }

    /// Runs 30 LM epochs of `p` from `w` and checks that every accepted step lowers the error
    /// and that the error ends below half its start.
    pub(crate) fn assert_lm_lowers_the_error<P: Simulated>(p: &P, w: &[f64]) {
        let init: Vec<f32> = w.iter().map(|&v| v as f32).collect();
        let mut lm = LmSimulation::new(p, &init, &LmConfig::with_epochs(30));
        let history = errors_of(&mut lm, 30);
        assert!(history.windows(2).all(|w| w[1] < w[0]), "{history:?}");
        assert!(*history.last().unwrap() < 0.5 * history[0], "{history:?}");
    }

    /// The nonlinear part's distance from its start after 30 LM epochs at weight decay `alpha`,
    /// and the run's errors (each the simulation error plus the decay's term).
    fn decayed_run(p: &NarxSimulation, w: &[f64], alpha: f64) -> (f64, Vec<f64>) {
        let init: Vec<f32> = w.iter().map(|&v| v as f32).collect();
        let cfg = LmConfig {
            weight_decay: alpha,
            ..LmConfig::with_epochs(30)
        };
        let mut lm = LmSimulation::new(p, &init, &cfg);
        let history = errors_of(&mut lm, 30);
        let moved = lm
            .weights()
            .iter()
            .zip(&init)
            .take(p.nonlinear().end)
            .map(|(a, b)| ((a - b) as f64).powi(2))
            .sum::<f64>()
            .sqrt();
        (moved, history)
    }

    #[test]
    fn a_weight_decay_keeps_the_nonlinear_part_nearer_its_start() {
        let (p, w) = problem(OutputActivation::Linear);
        let (free, _) = decayed_run(&p, &w, 0.0);
        let (held, history) = decayed_run(&p, &w, 0.1);
        assert!(held < 0.5 * free, "moved {held} with decay, {free} without");
        // Every accepted step lowers the error with the decay's term in it.
        assert!(history.windows(2).all(|w| w[1] < w[0]), "{history:?}");
        assert!(*history.last().unwrap() < history[0], "{history:?}");
    }

    #[test]
    fn its_error_is_the_twins_simulation_error() {
        let (p, w) = problem(OutputActivation::Linear);
        assert_error_is_the_twins(&p, &w);
    }

    #[test]
    fn lm_lowers_the_simulation_error_and_refuses_worse_steps() {
        let (p, w) = problem(OutputActivation::Linear);
        assert_lm_lowers_the_error(&p, &w);
    }
}
