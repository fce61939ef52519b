//! The simulation (free-run) error of a NARX network over windows of a recorded series: the CPU
//! twin of `shaders/narx_sim.wgsl`.
//!
//! Each window is simulated from the measured outputs before it: the regressors hold the past
//! inputs and the model's own past outputs within the window, the measured ones before its
//! start. A simulated output is held in [`BAND`] (a NaN at its top) before it is fed back, so a
//! diverging particle keeps a large finite error. The error is ½ Σ (held − measured)², one f32
//! running sum over every window, step and output in that order (the shader has no f64).

use crate::det_math::sigmoid_lanes;
#[cfg(target_arch = "x86_64")]
use crate::lane_layers_avx2;
use crate::layout::{MlpLayout, OutputActivation};
use crate::swarm::Objective;
use crate::vector_unit::{self, Spelling, Unit};

/// The normalised band a simulated output is held in before it is fed back.
pub const BAND: (f32, f32) = (-1.0, 2.0);

/// A simulated output held in [`BAND`], a NaN at its top (every simulation objective's hold).
#[inline(always)]
pub fn hold_output(v: f32) -> f32 {
    if v.is_nan() {
        BAND.1
    } else {
        v.clamp(BAND.0, BAND.1)
    }
}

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
    /// A linear path beside the network (`--model narx-linear`): per output one coefficient a
    /// regressor, after the network's weights, added to the network's linear output neuron
    /// (ŷ = Σ s·φ + network(φ)).
    pub linear: bool,
}

/// Particles simulated side by side: each lane is one particle, with one particle's arithmetic
/// step for step, so a lane's result has its bits. 32: under AVX2 two neurons' four vectors
/// each are the eight chains in flight of one group (`lane_layers_avx2`), and a lane
/// group of 32 wastes fewer lanes on a small swarm than one of 64.
pub const LANES: usize = 32;
type Lanes = [f32; LANES];

impl NarxSimulation {
    /// Simulated steps per evaluation of one particle.
    pub fn steps(&self) -> usize {
        self.windows.iter().map(|w| w[1] as usize).sum()
    }

    /// Parameters of one particle: the network's, then the linear path's.
    pub fn params(&self) -> usize {
        let skip = if self.linear {
            self.layout.inputs() * self.layout.outputs()
        } else {
            0
        };
        self.layout.params() + skip
    }

    /// ½ Σ squared simulation error of up to [`LANES`] particles (`weights[p][l]`: parameter p
    /// of lane l), on `unit`; every unit computes the same numbers (Rust never fuses a multiply
    /// and an add).
    fn error_lanes_on(&self, unit: Unit, weights: &[Lanes]) -> Lanes {
        vector_unit::on_unit!(unit, spelling => (sim: &NarxSimulation = self, weights: &[Lanes] = weights) -> Lanes {
            sim.error_lanes_impl(spelling, weights)
        })
    }

    /// Under an AVX2 spelling the layers run in its intrinsics ([`crate::lane_layers_avx2`]),
    /// the same bits.
    #[inline(always)]
    fn error_lanes_impl<S: Spelling>(&self, spelling: S, weights: &[Lanes]) -> Lanes {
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
                    let (w, inputs, out) =
                        (&weights[off..], &before[l][..n_in], &mut after[0][..n_next]);
                    match spelling.avx2() {
                        #[cfg(target_arch = "x86_64")]
                        Some(proof) => {
                            if sigmoid_layer {
                                lane_layers_avx2::sigmoid_layer(proof, layout.gain, w, inputs, out);
                            } else {
                                lane_layers_avx2::linear_layer(proof, w, inputs, out);
                            }
                            continue;
                        }
                        _ => {}
                    }
                    for (j, o) in out.iter_mut().enumerate() {
                        let row = &w[j * (n_in + 1)..(j + 1) * (n_in + 1)];
                        let mut net = [0.0f32; LANES];
                        for (wi, a) in row[..n_in].iter().zip(inputs) {
                            for q in 0..LANES {
                                net[q] += wi[q] * a[q];
                            }
                        }
                        for q in 0..LANES {
                            o[q] = net[q] - row[n_in][q];
                        }
                        if sigmoid_layer {
                            sigmoid_lanes::<false, LANES>(layout.gain, o);
                        }
                    }
                }
                let skip = layout.params();
                let n_in = layout.inputs();
                for k in 0..n_out {
                    let mut d = acts[last][k];
                    if self.linear {
                        // The linear path: Σ s_ki φ_i from 0, then added to the network's output.
                        let row = &weights[skip + k * n_in..skip + (k + 1) * n_in];
                        let mut lin = [0.0f32; LANES];
                        for (si, a) in row.iter().zip(&acts[0]) {
                            for q in 0..LANES {
                                lin[q] += si[q] * a[q];
                            }
                        }
                        for q in 0..LANES {
                            d[q] += lin[q];
                        }
                    }
                    let mut held = [0.0f32; LANES];
                    for q in 0..LANES {
                        held[q] = hold_output(d[q]);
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
        self.params()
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
            let total = self.error_lanes_on(vector_unit::active(), &weights);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::Numerics;

    #[test]
    fn every_vector_unit_simulates_sixteen_particles_to_the_same_bits() {
        // A 4-6-1 net (lags 2,2) over two windows of a made-up series.
        let n = 90;
        let u: Vec<f32> = (0..n)
            .map(|t| (t as f32 * 0.37).sin() * 0.5 + 0.5)
            .collect();
        let y: Vec<f32> = (0..n)
            .map(|t| (t as f32 * 0.11).cos() * 0.4 + 0.5)
            .collect();
        let layout = MlpLayout {
            layers: vec![4, 6, 1],
            gain: 1.0,
            output: OutputActivation::Linear,
            numerics: Numerics::Exact,
        };
        let dims = layout.params();
        let sim = NarxSimulation {
            layout,
            nu: 2,
            ny: 2,
            delay: 1,
            u: vec![u],
            y: vec![y],
            windows: vec![[2, 40], [50, 38]],
            origin: vec![0.0; dims + 4],
            linear: true,
        };
        // Weights large enough to saturate some sigmoids and push outputs into the band's clamp
        // (the linear path's four coefficients last).
        let weights: Vec<Lanes> = (0..sim.params())
            .map(|p| std::array::from_fn(|l| ((p * 16 + l) as f32 * 0.731).sin() * 3.0))
            .collect();
        let scalar = sim.error_lanes_on(Unit::Scalar, &weights);
        let units = vector_unit::available();
        if units.len() < 3 {
            eprintln!(
                "NOT TESTED here: the vector units this processor lacks (it has {:?})",
                units.iter().map(|u| u.level().name()).collect::<Vec<_>>()
            );
        }
        for unit in units {
            let lanes = sim.error_lanes_on(unit, &weights);
            assert_eq!(
                lanes.map(f32::to_bits),
                scalar.map(f32::to_bits),
                "{:?}",
                unit.level()
            );
        }
        assert!(scalar.iter().all(|e| e.is_finite() && *e > 0.0));
    }
}
