//! The simulation (free-run) error of a NARX network over windows of a recorded series: the CPU
//! twin of `shaders/narx_sim.wgsl`.
//!
//! Each window is simulated from the measured outputs before it: the regressors hold the past
//! inputs and the model's own past outputs within the window, the measured ones before its
//! start. A simulated output is held in [`BAND`] (a NaN at its top) before it is fed back, so a
//! diverging particle keeps a large finite error. The error is ½ Σ (held − measured)², one f32
//! running sum over every window, step and output in that order (the shader has no f64).

use crate::det_math::sigmoid;
use crate::layout::{MlpLayout, OutputActivation};
use crate::swarm::Objective;

/// The normalised band a simulated output is held in before it is fed back.
pub const BAND: (f32, f32) = (-1.0, 2.0);

/// A NARX network's simulation problem: the series, the lag structure and the windows.
#[derive(Clone, Debug, PartialEq)]
pub struct NarxSimulation {
    /// The network (regressors in, outputs out).
    pub layout: MlpLayout,
    /// Past inputs per input series (n_u).
    pub nu: usize,
    /// Past outputs per output series (n_y).
    pub ny: usize,
    /// Input delay n_k (1: the newest input used is u(t−1)).
    pub delay: usize,
    /// Normalised input series.
    pub u: Vec<Vec<f32>>,
    /// Normalised measured output series.
    pub y: Vec<Vec<f32>>,
    /// Windows as (first simulated step, steps); each starts at least max(n_u + n_k − 1, n_y)
    /// steps into its series.
    pub windows: Vec<[u32; 2]>,
    /// A particle's position is its offset from these weights (a warm start); zeros otherwise.
    pub origin: Vec<f32>,
}

/// Particles simulated side by side: each lane is one particle, with one particle's arithmetic
/// step for step, so a lane's result has its bits.
pub const LANES: usize = 16;
type Lanes = [f32; LANES];

impl NarxSimulation {
    /// Simulated steps per evaluation of one particle.
    pub fn steps(&self) -> usize {
        self.windows.iter().map(|w| w[1] as usize).sum()
    }

    /// ½ Σ squared simulation error of up to [`LANES`] particles (`weights[p][l]`: parameter p
    /// of lane l), on the widest vector unit the processor has; every path computes the same
    /// numbers (Rust never fuses a multiply and an add).
    fn error_lanes(&self, weights: &[Lanes]) -> Lanes {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("avx512dq")
            {
                // SAFETY: the features were just detected on this processor.
                return unsafe { self.error_lanes_avx512(weights) };
            }
        }
        self.error_lanes_impl(weights)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2")]
    fn error_lanes_avx512(&self, weights: &[Lanes]) -> Lanes {
        self.error_lanes_impl(weights)
    }

    #[inline(always)]
    fn error_lanes_impl(&self, weights: &[Lanes]) -> Lanes {
        let layout = &self.layout;
        let n_out = self.y.len();
        let last = layout.layers.len() - 1;
        let mut acts: Vec<Vec<Lanes>> = layout
            .layers
            .iter()
            .map(|&n| vec![[0.0; LANES]; n])
            .collect();
        let mut sim: Vec<Vec<Lanes>> = vec![Vec::new(); n_out];
        let mut total = [0.0f32; LANES];
        for &[start, len] in &self.windows {
            let (start, len) = (start as usize, len as usize);
            sim.iter_mut().for_each(Vec::clear);
            for t in start..start + len {
                let mut r = 0;
                for series in &self.u {
                    for j in 0..self.nu {
                        acts[0][r] = [series[t - self.delay - j]; LANES];
                        r += 1;
                    }
                }
                for (simulated, measured) in sim.iter().zip(&self.y) {
                    for lag in 1..=self.ny {
                        let back = t - lag;
                        acts[0][r] = if back >= start {
                            simulated[back - start]
                        } else {
                            [measured[back]; LANES]
                        };
                        r += 1;
                    }
                }
                for l in 0..last {
                    let (n_in, n_next) = (layout.layers[l], layout.layers[l + 1]);
                    let off = layout.layer_offset(l);
                    let sigmoid_layer = l + 1 < last || layout.output == OutputActivation::Sigmoid;
                    let (before, after) = acts.split_at_mut(l + 1);
                    for (j, o) in after[0].iter_mut().enumerate().take(n_next) {
                        let row = &weights[off + j * (n_in + 1)..off + (j + 1) * (n_in + 1)];
                        let mut net = [0.0f32; LANES];
                        for (wi, a) in row[..n_in].iter().zip(&before[l]) {
                            for q in 0..LANES {
                                net[q] += wi[q] * a[q];
                            }
                        }
                        for q in 0..LANES {
                            net[q] -= row[n_in][q];
                            o[q] = if sigmoid_layer {
                                sigmoid::<false>(layout.gain, net[q])
                            } else {
                                net[q]
                            };
                        }
                    }
                }
                for k in 0..n_out {
                    let d = acts[last][k];
                    let mut held = [0.0f32; LANES];
                    for q in 0..LANES {
                        held[q] = if d[q].is_nan() {
                            BAND.1
                        } else {
                            d[q].clamp(BAND.0, BAND.1)
                        };
                        let e = held[q] - self.y[k][t];
                        total[q] += e * e;
                    }
                    sim[k].push(held);
                }
            }
        }
        total
    }
}

impl Objective for NarxSimulation {
    fn dims(&self) -> usize {
        self.layout.params()
    }

    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
        let dims = self.dims();
        let mut weights = vec![[0.0f32; LANES]; dims];
        for (group, out) in positions
            .chunks(dims * LANES)
            .zip(fitness.chunks_mut(LANES))
        {
            // Lanes past the last particle repeat the first one; their results are dropped.
            for (p, w) in weights.iter_mut().enumerate() {
                for (q, lane) in w.iter_mut().enumerate() {
                    let particle = if q * dims < group.len() { q } else { 0 };
                    *lane = self.origin[p] + group[particle * dims + p];
                }
            }
            let total = self.error_lanes(&weights);
            for (f, t) in out.iter_mut().zip(total) {
                *f = 0.5 * t;
            }
        }
    }

    /// A call simulates [`LANES`] particles at once.
    fn grain(&self) -> usize {
        LANES
    }
}
