//! The simulation (free-run) error of a neural state-space model over windows of a recorded
//! series: the CPU twin of `shaders/ss_sim.wgsl`.
//!
//! The model (normalised scale, strictly proper like a NARX model with delay 1):
//!
//! ```text
//! x(t0)   = E [z(t0); 1]                      z: the n past inputs and measured outputs
//! ŷ(t)    = C x(t) + g(x(t))                  g: states → H sigmoid neurons → outputs
//! x(t+1)  = A x(t) + B u(t) + f(x(t), u(t))   f: states, inputs → H sigmoid neurons → states
//! ```
//!
//! The encoder E is linear: with f and g at zero the model is a linear state-space model whose
//! states are exact functions of the past n samples (an ARX model's observable realisation has
//! such states), so a least-squares ARX fit gives a starting point that simulates exactly as the
//! ARX model does. Each window starts from its own encoded state (multiple shooting), so a
//! window never needs the simulated past of another.
//!
//! A state is held in ±[`STATE_BOUND`] (a NaN at the top) after each update and an output in
//! [`BAND`](crate::narx_sim::BAND) before it is scored, so a diverging particle keeps a large finite error. The error
//! is ½ Σ (held − measured)², one f32 running sum over every window, step and output in that
//! order (the shader has no f64).

use crate::det_math::sigmoid_lanes;
use crate::layout::{MlpLayout, Numerics, OutputActivation};
use crate::narx_sim::hold_output;
use crate::swarm::Objective;
use crate::vector_unit::{self, Portable, Spelling, Unit};

/// The bound a simulated state is held in (normalised scale: a state of a model of [0, 1]
/// data lives near that range, so the bound is only reached by a diverging model).
pub const STATE_BOUND: f32 = 100.0;

/// The shape of a neural state-space model and where each part sits in a parameter vector:
/// A (states × states), B (states × inputs), C (outputs × states), E (states × (encoder inputs
/// + 1), the constant last), then f's and g's weights in the network order of [`MlpLayout`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateSpaceLayout {
    /// States n_x.
    pub states: usize,
    /// Input series n_u.
    pub inputs: usize,
    /// Output series n_y.
    pub outputs: usize,
    /// Sigmoid neurons of f and of g.
    pub hidden: usize,
    /// Past samples of every input and output the encoder reads.
    pub lags: usize,
    /// Sigmoid gain λ.
    pub gain: f32,
}

impl StateSpaceLayout {
    /// The encoder's inputs: per input series its `lags` past values (newest first), then per
    /// output series likewise (a NARX regressor's order with n_u = n_y = lags, delay 1).
    pub fn encoder_inputs(&self) -> usize {
        self.lags * (self.inputs + self.outputs)
    }

    /// f: states and inputs → hidden → states.
    pub fn f_layout(&self) -> MlpLayout {
        self.net(vec![self.states + self.inputs, self.hidden, self.states])
    }

    /// g: states → hidden → outputs.
    pub fn g_layout(&self) -> MlpLayout {
        self.net(vec![self.states, self.hidden, self.outputs])
    }

    fn net(&self, layers: Vec<usize>) -> MlpLayout {
        MlpLayout {
            layers,
            gain: self.gain,
            output: OutputActivation::Linear,
            numerics: Numerics::Exact,
        }
    }

    /// Offset of B.
    pub fn b_offset(&self) -> usize {
        self.states * self.states
    }

    /// Offset of C.
    pub fn c_offset(&self) -> usize {
        self.b_offset() + self.states * self.inputs
    }

    /// Offset of E.
    pub fn e_offset(&self) -> usize {
        self.c_offset() + self.outputs * self.states
    }

    /// Offset of f's weights.
    pub fn f_offset(&self) -> usize {
        self.e_offset() + self.states * (self.encoder_inputs() + 1)
    }

    /// Offset of g's weights.
    pub fn g_offset(&self) -> usize {
        self.f_offset() + self.f_layout().params()
    }

    /// Parameters of one model.
    pub fn params(&self) -> usize {
        self.g_offset() + self.g_layout().params()
    }

    /// The widest vector one step holds (states, f's inputs, hidden neurons).
    pub fn max_width(&self) -> usize {
        (self.states + self.inputs)
            .max(self.hidden)
            .max(self.outputs)
    }
}

/// A neural state-space model's simulation problem: the series and the windows.
#[derive(Clone, Debug, PartialEq)]
pub struct StateSpaceSimulation {
    /// The model's shape.
    pub layout: StateSpaceLayout,
    /// Normalised input series.
    pub u: Vec<Vec<f32>>,
    /// Normalised measured output series.
    pub y: Vec<Vec<f32>>,
    /// Windows as (first simulated step, steps); each starts at least `lags` steps into its
    /// series.
    pub windows: Vec<[u32; 2]>,
    /// A particle's position is its offset from these parameters (the realisation it starts
    /// from).
    pub origin: Vec<f32>,
}

/// Particles simulated side by side: each lane is one particle, with one particle's arithmetic
/// step for step, so a lane's result has its bits. 64: under AVX2 a neuron's eight vectors are
/// the eight chains in flight of one group (`lane_layers_avx2`), which keep the vector unit
/// busy while each chain waits on its latency.
pub const LANES: usize = 64;
type Lanes = [f32; LANES];

/// A state held in ±[`STATE_BOUND`], a NaN at the top.
#[inline(always)]
fn hold_state(v: f32) -> f32 {
    if v.is_nan() {
        STATE_BOUND
    } else {
        v.clamp(-STATE_BOUND, STATE_BOUND)
    }
}

/// One sigmoid layer of lanes: `out[j] = σ(λ (Σ_i w[j][i] · input[i] − θ_j))`; under an AVX2
/// spelling in its intrinsics ([`crate::lane_layers_avx2`]), the same bits.
#[inline(always)]
fn hidden_layer<S: Spelling>(
    spelling: S,
    gain: f32,
    w: &[Lanes],
    input: &[Lanes],
    out: &mut [Lanes],
) {
    match spelling.avx2() {
        #[cfg(target_arch = "x86_64")]
        Some(proof) => return crate::lane_layers_avx2::sigmoid_layer(proof, gain, w, input, out),
        _ => {}
    }
    let n_in = input.len();
    for (j, o) in out.iter_mut().enumerate() {
        let row = &w[j * (n_in + 1)..(j + 1) * (n_in + 1)];
        let mut net = [0.0f32; LANES];
        for (wi, a) in row[..n_in].iter().zip(input) {
            for q in 0..LANES {
                net[q] += wi[q] * a[q];
            }
        }
        for q in 0..LANES {
            o[q] = net[q] - row[n_in][q];
        }
        sigmoid_lanes::<false, LANES>(gain, o);
    }
}

/// One output of a linear part plus a network's linear output neuron:
/// `Σ_i m[i] · x[i] + (Σ_j w[j] · h[j] − θ)`; under an AVX2 spelling in its intrinsics.
#[inline(always)]
fn linear_plus_net<S: Spelling>(
    spelling: S,
    m: &[Lanes],
    x: &[Lanes],
    w: &[Lanes],
    h: &[Lanes],
) -> Lanes {
    match spelling.avx2() {
        #[cfg(target_arch = "x86_64")]
        Some(proof) => return crate::lane_layers_avx2::linear_plus_net(proof, (m, x), (w, h)),
        _ => {}
    }
    let mut acc = [0.0f32; LANES];
    for (mi, xi) in m.iter().zip(x) {
        for q in 0..LANES {
            acc[q] += mi[q] * xi[q];
        }
    }
    let mut net = [0.0f32; LANES];
    for (wj, hj) in w[..h.len()].iter().zip(h) {
        for q in 0..LANES {
            net[q] += wj[q] * hj[q];
        }
    }
    let theta = w[h.len()];
    for q in 0..LANES {
        net[q] -= theta[q];
        acc[q] += net[q];
    }
    acc
}

/// The parameter vector of lanes cut into its parts.
struct Parts<'w> {
    a: &'w [Lanes],
    b: &'w [Lanes],
    c: &'w [Lanes],
    e: &'w [Lanes],
    f: &'w [Lanes],
    g: &'w [Lanes],
}

impl<'w> Parts<'w> {
    #[inline(always)]
    fn of(layout: &StateSpaceLayout, weights: &'w [Lanes]) -> Self {
        Self {
            a: &weights[..layout.b_offset()],
            b: &weights[layout.b_offset()..layout.c_offset()],
            c: &weights[layout.c_offset()..layout.e_offset()],
            e: &weights[layout.e_offset()..layout.f_offset()],
            f: &weights[layout.f_offset()..layout.g_offset()],
            g: &weights[layout.g_offset()..layout.params()],
        }
    }
}

/// The encoder: x = E [z; 1], each state held.
#[inline(always)]
fn encode(e: &[Lanes], z: &[Lanes], x: &mut [Lanes]) {
    let nz = z.len();
    for (i, xi) in x.iter_mut().enumerate() {
        let row = &e[i * (nz + 1)..(i + 1) * (nz + 1)];
        let mut acc = [0.0f32; LANES];
        for (ei, zi) in row[..nz].iter().zip(z) {
            for q in 0..LANES {
                acc[q] += ei[q] * zi[q];
            }
        }
        for q in 0..LANES {
            acc[q] += row[nz][q];
            xi[q] = hold_state(acc[q]);
        }
    }
}

/// ŷ = C x + g(x), each output held, passed to `emit(k, held)`.
#[inline(always)]
fn outputs<S: Spelling>(
    spelling: S,
    layout: &StateSpaceLayout,
    parts: &Parts<'_>,
    x: &[Lanes],
    h: &mut [Lanes],
    mut emit: impl FnMut(usize, &Lanes),
) {
    let (nx, nh) = (layout.states, layout.hidden);
    let g_out = nh * (nx + 1);
    hidden_layer(spelling, layout.gain, &parts.g[..g_out], x, h);
    for k in 0..layout.outputs {
        let w = &parts.g[g_out + k * (nh + 1)..g_out + (k + 1) * (nh + 1)];
        let mut d = linear_plus_net(spelling, &parts.c[k * nx..(k + 1) * nx], x, w, h);
        for v in &mut d {
            *v = hold_output(*v);
        }
        emit(k, &d);
    }
}

/// The model of up to [`LANES`] particles (`weights[p][l]`: parameter p of lane l) run over
/// `windows` of the series `u`, `y`; `emit(t, k, held)` receives every held output in the
/// error's order.
#[inline(always)]
fn run_lanes<S: Spelling>(
    spelling: S,
    layout: &StateSpaceLayout,
    (u, y): (&[Vec<f32>], &[Vec<f32>]),
    windows: &[[u32; 2]],
    weights: &[Lanes],
    mut emit: impl FnMut(usize, usize, &Lanes),
) {
    let (nx, nu, nh) = (layout.states, layout.inputs, layout.hidden);
    let parts = Parts::of(layout, weights);
    let f_out = nh * (nx + nu + 1);
    let mut z = vec![[0.0f32; LANES]; layout.encoder_inputs()];
    let mut x = vec![[0.0f32; LANES]; nx];
    let mut next = vec![[0.0f32; LANES]; nx];
    let mut v = vec![[0.0f32; LANES]; nx + nu];
    let mut h = vec![[0.0f32; LANES]; nh];
    for &[start, len] in windows {
        let (start, len) = (start as usize, len as usize);
        // The encoder's inputs: the past inputs, then the past measured outputs.
        let mut r = 0;
        for series in u {
            for j in 0..layout.lags {
                z[r] = [series[start - 1 - j]; LANES];
                r += 1;
            }
        }
        for series in y {
            for lag in 1..=layout.lags {
                z[r] = [series[start - lag]; LANES];
                r += 1;
            }
        }
        encode(parts.e, &z, &mut x);
        for t in start..start + len {
            outputs(spelling, layout, &parts, &x, &mut h, |k, held| {
                emit(t, k, held)
            });
            // x(t+1) = A x + B u(t) + f(x, u(t)).
            v[..nx].copy_from_slice(&x);
            for (m, series) in u.iter().enumerate() {
                v[nx + m] = [series[t]; LANES];
            }
            hidden_layer(spelling, layout.gain, &parts.f[..f_out], &v, &mut h);
            for (i, ni) in next.iter_mut().enumerate() {
                let w = &parts.f[f_out + i * (nh + 1)..f_out + (i + 1) * (nh + 1)];
                let mut acc = linear_plus_net(spelling, &parts.a[i * nx..(i + 1) * nx], &x, w, &h);
                let row = &parts.b[i * nu..(i + 1) * nu];
                for (bm, um) in row.iter().zip(&v[nx..]) {
                    for q in 0..LANES {
                        acc[q] += bm[q] * um[q];
                    }
                }
                for (n, a) in ni.iter_mut().zip(acc) {
                    *n = hold_state(a);
                }
            }
            std::mem::swap(&mut x, &mut next);
        }
    }
}

impl StateSpaceSimulation {
    /// Simulated steps per evaluation of one particle.
    pub fn steps(&self) -> usize {
        self.windows.iter().map(|w| w[1] as usize).sum()
    }

    /// ½ Σ squared simulation error of up to [`LANES`] particles on `unit`; every unit
    /// computes the same numbers (Rust never fuses a multiply and an add).
    fn error_lanes_on(&self, unit: Unit, weights: &[Lanes]) -> Lanes {
        vector_unit::on_unit!(unit, spelling => (sim: &StateSpaceSimulation = self, weights: &[Lanes] = weights) -> Lanes {
            sim.error_lanes_impl(spelling, weights)
        })
    }

    #[inline(always)]
    fn error_lanes_impl<S: Spelling>(&self, spelling: S, weights: &[Lanes]) -> Lanes {
        let mut total = [0.0f32; LANES];
        run_lanes(
            spelling,
            &self.layout,
            (&self.u, &self.y),
            &self.windows,
            weights,
            |t, k, held| {
                let measured = self.y[k][t];
                for q in 0..LANES {
                    let e = held[q] - measured;
                    total[q] += e * e;
                }
            },
        );
        total
    }
}

impl Objective for StateSpaceSimulation {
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

/// One model's held outputs over `windows` of the series (per window and step, per output), in
/// the arithmetic of the error: a window of one step is the one-step-ahead prediction from the
/// encoded state, a window over a whole record its free run.
pub fn simulate(
    layout: &StateSpaceLayout,
    weights: &[f32],
    (u, y): (&[Vec<f32>], &[Vec<f32>]),
    windows: &[[u32; 2]],
) -> Vec<Vec<f32>> {
    let lanes: Vec<Lanes> = weights.iter().map(|&w| [w; LANES]).collect();
    let mut out: Vec<Vec<f32>> = Vec::new();
    run_lanes(Portable, layout, (u, y), windows, &lanes, |_, k, held| {
        if k == 0 {
            out.push(Vec::with_capacity(layout.outputs));
        }
        if let Some(row) = out.last_mut() {
            row.push(held[0]);
        }
    });
    out
}

/// One model's one-step-ahead prediction from the encoder's inputs `z` (a NARX regressor of
/// lags n, n and delay 1): ŷ = C x + g(x) with x = E [z; 1], held as in the error.
pub fn predict_from(layout: &StateSpaceLayout, weights: &[f32], z: &[f32]) -> Vec<f32> {
    let lanes: Vec<Lanes> = weights.iter().map(|&w| [w; LANES]).collect();
    let parts = Parts::of(layout, &lanes);
    let z: Vec<Lanes> = z.iter().map(|&v| [v; LANES]).collect();
    let mut x = vec![[0.0f32; LANES]; layout.states];
    let mut h = vec![[0.0f32; LANES]; layout.hidden];
    encode(parts.e, &z, &mut x);
    let mut out = vec![0.0; layout.outputs];
    outputs(Portable, layout, &parts, &x, &mut h, |k, held| {
        out[k] = held[0]
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn problem() -> StateSpaceSimulation {
        let n = 90;
        let u: Vec<f32> = (0..n)
            .map(|t| (t as f32 * 0.37).sin() * 0.5 + 0.5)
            .collect();
        let y: Vec<f32> = (0..n)
            .map(|t| (t as f32 * 0.11).cos() * 0.4 + 0.5)
            .collect();
        let layout = StateSpaceLayout {
            states: 2,
            inputs: 1,
            outputs: 1,
            hidden: 5,
            lags: 2,
            gain: 1.0,
        };
        StateSpaceSimulation {
            layout,
            u: vec![u],
            y: vec![y],
            windows: vec![[2, 40], [50, 38]],
            origin: vec![0.0; layout.params()],
        }
    }

    #[test]
    fn the_parameter_vector_is_a_b_c_e_then_f_and_g() {
        let l = problem().layout;
        // A 4, B 2, C 2, E 2 × (4 + 1), f 5·(3+1) + 2·(5+1), g 5·(2+1) + 1·(5+1).
        assert_eq!(
            (l.b_offset(), l.c_offset(), l.e_offset(), l.f_offset()),
            (4, 6, 8, 18)
        );
        assert_eq!(l.g_offset(), 18 + 32);
        assert_eq!(l.params(), 50 + 21);
    }

    #[test]
    fn every_vector_unit_simulates_a_lane_group_of_particles_to_the_same_bits() {
        let sim = problem();
        let dims = sim.layout.params();
        // Weights large enough to saturate some sigmoids and reach both holds.
        let weights: Vec<Lanes> = (0..dims)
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

    #[test]
    fn a_diverging_model_scores_a_large_finite_error() {
        let mut sim = problem();
        // A = 3 I: the states grow threefold a step until they are held.
        let l = sim.layout;
        sim.origin[0] = 3.0;
        sim.origin[l.states + 1] = 3.0;
        sim.origin[l.e_offset()] = 1.0;
        sim.origin[l.c_offset()] = 1.0;
        let mut fitness = [0.0f32];
        sim.evaluate(&vec![0.0; l.params()], &mut fitness);
        assert!(fitness[0].is_finite());
        // Most of the 78 steps sit at the band's top, 2 against outputs near 0.5.
        assert!(fitness[0] > 0.5 * 60.0 * 1.0, "{}", fitness[0]);
    }

    #[test]
    fn the_error_is_half_the_squared_difference_of_the_simulated_outputs() {
        let sim = problem();
        let dims = sim.layout.params();
        let w: Vec<f32> = (0..dims).map(|p| (p as f32 * 0.29).cos() * 0.3).collect();
        let held = simulate(&sim.layout, &w, (&sim.u, &sim.y), &sim.windows);
        let mut total = 0.0f32;
        let mut rows = held.iter();
        for &[start, len] in &sim.windows {
            for t in start..start + len {
                let e = rows.next().unwrap()[0] - sim.y[0][t as usize];
                total += e * e;
            }
        }
        let mut fitness = [0.0f32];
        sim.evaluate(&w, &mut fitness);
        assert_eq!(fitness[0].to_bits(), (0.5 * total).to_bits());
    }

    #[test]
    fn a_one_step_window_is_the_prediction_from_the_encoded_past() {
        let sim = problem();
        let dims = sim.layout.params();
        let w: Vec<f32> = (0..dims).map(|p| (p as f32 * 0.41).sin() * 0.4).collect();
        let t = 30;
        let one = simulate(&sim.layout, &w, (&sim.u, &sim.y), &[[t as u32, 1]]);
        let z = [
            sim.u[0][t - 1],
            sim.u[0][t - 2],
            sim.y[0][t - 1],
            sim.y[0][t - 2],
        ];
        assert_eq!(one, vec![predict_from(&sim.layout, &w, &z)]);
    }
}
