//! LM on a neural state-space model's simulation error (`--model ss --method lm`, and PSO–LM's
//! polishes of it): the model of [`psonn_fallback::ss_sim`] in f64, its Jacobian by forward
//! sensitivities of the state through the recurrence,
//!
//! ```text
//! S(t0)   = ∂x(t0)/∂w                      (the encoder's rows: z and 1)
//! dŷ/dw   = ∂ŷ/∂w + (C + ∂g/∂x) S(t)
//! S(t+1)  = ∂x(t+1)/∂w + (A + ∂f/∂x) S(t)
//! ```
//!
//! each window from its own encoded state (multiple shooting: no sensitivity crosses a window),
//! zero through a state held at ±[`STATE_BOUND`] or an output held at the band's edge (the
//! clamp's derivative), so a diverging trial is a large finite error that LM refuses.

use std::ops::Range;

use super::lm_sim::{held_output, sigmoid, Normal, Run, Simulated};
use psonn_fallback::ss_sim::{StateSpaceSimulation, STATE_BOUND};

/// A state held in ±[`STATE_BOUND`] (a NaN at the top), and whether the hold cut its
/// derivative.
fn held_state(v: f64) -> (f64, bool) {
    let bound = STATE_BOUND as f64;
    if v.is_nan() {
        (bound, true)
    } else {
        (v.clamp(-bound, bound), v.abs() > bound)
    }
}

/// Σ a_i b_i.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| p * q).sum()
}

/// A linear output neuron `Σ_j W_j h_j − θ`, its row (threshold last) from `row` in `w`.
fn output_neuron(w: &[f64], row: usize, h: &[f64]) -> f64 {
    dot(&w[row..row + h.len()], h) - w[row + h.len()]
}

/// One sigmoid layer's activations and slopes: `h_j = σ(λ (Σ_i W_ji v_i − θ_j))`, W's rows
/// (threshold last) from `offset` in `w`.
fn hidden(w: &[f64], offset: usize, gain: f64, v: &[f64], h: &mut [f64], slope: &mut [f64]) {
    let n = v.len();
    for (j, (hj, sj)) in h.iter_mut().zip(slope.iter_mut()).enumerate() {
        (*hj, *sj) = sigmoid(gain, output_neuron(w, offset + j * (n + 1), v));
    }
}

/// Adds to `out` (one quantity's derivative in every parameter) the derivative through a
/// network's linear output neuron `Σ_j W2_j h_j − θ2` over its hidden layer: the output
/// neuron's row (from `out_row`), the hidden layer's rows (from `hidden_offset`, inputs `v`),
/// and adds ∂/∂v to `dv` (to be carried through the inputs' own sensitivities).
fn through_net(
    w: &[f64],
    (hidden_offset, out_row): (usize, usize),
    (v, h, slope): (&[f64], &[f64], &[f64]),
    out: &mut [f64],
    dv: &mut [f64],
) {
    let (n, nh) = (v.len(), h.len());
    for j in 0..nh {
        out[out_row + j] += h[j];
        let c = w[out_row + j] * slope[j];
        let row = hidden_offset + j * (n + 1);
        for i in 0..n {
            out[row + i] += c * v[i];
            dv[i] += c * w[row + i];
        }
        out[row + n] -= c;
    }
    out[out_row + nh] -= 1.0;
}

impl Simulated for StateSpaceSimulation {
    fn run(&self, w: &[f64], jacobian: bool, keep: bool) -> Run {
        let l = &self.layout;
        let (nx, nu, nh) = (l.states, l.inputs, l.hidden);
        let (nz, params, gain) = (l.encoder_inputs(), l.params(), l.gain as f64);
        let (bo, co, eo, fo, go) = (
            l.b_offset(),
            l.c_offset(),
            l.e_offset(),
            l.f_offset(),
            l.g_offset(),
        );
        // The output layers of f and g.
        let (f_out, g_out) = (fo + nh * (nx + nu + 1), go + nh * (nx + 1));
        let mut normal = Normal::new(params, jacobian, keep);
        let sens_rows = if jacobian { nx } else { 0 };
        let (mut s, mut s_next) = (
            vec![vec![0.0; params]; sens_rows],
            vec![vec![0.0; params]; sens_rows],
        );
        let (mut x, mut x_next) = (vec![0.0; nx], vec![0.0; nx]);
        let (mut h, mut slope) = (vec![0.0; nh], vec![0.0; nh]);
        let mut z = vec![0.0; nz];
        let mut v = vec![0.0; nx + nu];
        let mut row = vec![0.0; if jacobian { params } else { 0 }];
        // ∂ŷ/∂x and ∂x(t+1)/∂[x; u] of the step.
        let (mut dx, mut dv) = (vec![0.0; nx], vec![0.0; nx + nu]);
        for &[start, len] in &self.windows {
            let (start, len) = (start as usize, len as usize);
            // The encoder's inputs (the twin's order): past inputs, then past measured outputs.
            let mut r = 0;
            for series in &self.u {
                for j in 0..l.lags {
                    z[r] = series[start - 1 - j] as f64;
                    r += 1;
                }
            }
            for series in &self.y {
                for lag in 1..=l.lags {
                    z[r] = series[start - lag] as f64;
                    r += 1;
                }
            }
            // x(t0) = E [z; 1], held.
            for i in 0..nx {
                let e_row = eo + i * (nz + 1);
                let a = dot(&w[e_row..e_row + nz], &z) + w[e_row + nz];
                let cut;
                (x[i], cut) = held_state(a);
                if jacobian {
                    s[i].fill(0.0);
                    if !cut {
                        s[i][e_row..e_row + nz].copy_from_slice(&z);
                        s[i][e_row + nz] = 1.0;
                    }
                }
            }
            for t in start..start + len {
                // ŷ = C x + g(x), each output held and scored.
                hidden(w, go, gain, &x, &mut h, &mut slope);
                for (k, measured) in self.y.iter().enumerate() {
                    let c = &w[co + k * nx..co + (k + 1) * nx];
                    let out_row = g_out + k * (nh + 1);
                    let d = dot(c, &x) + output_neuron(w, out_row, &h);
                    let (held, cut) = held_output(d);
                    let e = held - measured[t] as f64;
                    if !jacobian {
                        normal.add(held, e, &[]);
                        continue;
                    }
                    row.fill(0.0);
                    if !cut {
                        row[co + k * nx..co + (k + 1) * nx].copy_from_slice(&x);
                        // ∂ŷ/∂x = C + ∂g/∂x.
                        dx.copy_from_slice(c);
                        through_net(w, (go, out_row), (&x, &h, &slope), &mut row, &mut dx);
                        for (di, si) in dx.iter().zip(&s) {
                            if *di != 0.0 {
                                row.iter_mut().zip(si).for_each(|(r, q)| *r += di * q);
                            }
                        }
                    }
                    normal.add(held, e, &row);
                }
                // x(t+1) = A x + B u(t) + f(x, u(t)), held.
                v[..nx].copy_from_slice(&x);
                for (m, series) in self.u.iter().enumerate() {
                    v[nx + m] = series[t] as f64;
                }
                hidden(w, fo, gain, &v, &mut h, &mut slope);
                for i in 0..nx {
                    let a_row = &w[i * nx..(i + 1) * nx];
                    let b_row = &w[bo + i * nu..bo + (i + 1) * nu];
                    let out_row = f_out + i * (nh + 1);
                    let a = dot(a_row, &x) + output_neuron(w, out_row, &h) + dot(b_row, &v[nx..]);
                    let cut;
                    (x_next[i], cut) = held_state(a);
                    if !jacobian {
                        continue;
                    }
                    let sn = &mut s_next[i];
                    sn.fill(0.0);
                    if cut {
                        continue;
                    }
                    sn[i * nx..(i + 1) * nx].copy_from_slice(&x);
                    sn[bo + i * nu..bo + (i + 1) * nu].copy_from_slice(&v[nx..]);
                    // ∂x(t+1)/∂x = A + ∂f/∂x (and ∂f/∂u, unused: u is measured).
                    dv[..nx].copy_from_slice(a_row);
                    dv[nx..].fill(0.0);
                    through_net(w, (fo, out_row), (&v, &h, &slope), sn, &mut dv);
                    for (&jx, sl) in dv.iter().zip(&s) {
                        if jx != 0.0 {
                            sn.iter_mut().zip(sl).for_each(|(r, q)| *r += jx * q);
                        }
                    }
                }
                std::mem::swap(&mut x, &mut x_next);
                std::mem::swap(&mut s, &mut s_next);
            }
        }
        normal.finish()
    }

    fn simulated_steps(&self) -> usize {
        self.steps()
    }

    /// f's and g's weights: the linear realisation (A, B, C, the encoder) is not decayed.
    fn nonlinear(&self) -> Range<usize> {
        self.layout.f_offset()..self.layout.params()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optim::lm_sim::tests::{
        assert_error_is_the_twins, assert_lm_lowers_the_error, assert_rows_match_finite_differences,
    };
    use psonn_fallback::narx_sim::BAND;
    use psonn_fallback::ss_sim::StateSpaceLayout;

    /// A 2-state, 1-input, 1-output model on a deterministic series, two windows, and
    /// parameters small enough that no state or output reaches its hold.
    fn problem() -> (StateSpaceSimulation, Vec<f64>) {
        let layout = StateSpaceLayout {
            states: 2,
            inputs: 1,
            outputs: 1,
            hidden: 3,
            lags: 2,
            gain: 1.0,
        };
        let n = 70;
        let u: Vec<f32> = (0..n).map(|t| 0.5 + 0.4 * (t as f32 * 0.3).sin()).collect();
        let mut y = vec![0.3f32; n];
        for t in 2..n {
            y[t] = 0.5 * y[t - 1] - 0.1 * y[t - 2] + 0.4 * u[t - 1] * u[t - 1];
        }
        let w: Vec<f64> = (0..layout.params())
            .map(|i| 0.3 * (i as f64 * 1.7).sin())
            .collect();
        let p = StateSpaceSimulation {
            layout,
            u: vec![u],
            y: vec![y],
            windows: vec![[3, 25], [30, 40]],
            origin: vec![0.0; layout.params()],
        };
        (p, w)
    }

    /// Checks every Jacobian row of `w`'s run against central differences.
    fn assert_jacobian_matches_finite_differences(p: &StateSpaceSimulation, w: &[f64]) {
        assert_rows_match_finite_differences(|v, jacobian| p.run(v, jacobian, true).rows, w, "");
    }

    #[test]
    fn the_sensitivity_jacobian_equals_finite_differences() {
        let (p, w) = problem();
        assert_eq!(p.run(&w, true, true).rows.len(), 65);
        assert_jacobian_matches_finite_differences(&p, &w);
    }

    #[test]
    fn a_weight_decay_holds_f_and_g_but_not_the_linear_realisation() {
        use crate::optim::descent::Descent;
        use crate::optim::lm::LmConfig;
        use crate::optim::lm_sim::LmSimulation;
        let (p, w) = problem();
        let init: Vec<f32> = w.iter().map(|&v| v as f32).collect();
        let cfg = LmConfig {
            weight_decay: 1e6,
            ..LmConfig::with_epochs(20)
        };
        let mut lm = LmSimulation::new(&p, &init, &cfg);
        for _ in 0..20 {
            if lm.epoch().halt.is_some() {
                break;
            }
        }
        let end = lm.weights();
        let moved =
            |r: std::ops::Range<usize>| r.map(|i| (end[i] - init[i]).abs()).fold(0.0f32, f32::max);
        let f = p.layout.f_offset();
        assert!(
            moved(f..p.layout.params()) < 1e-4,
            "f and g moved {}",
            moved(f..p.layout.params())
        );
        assert!(
            moved(0..f) > 1e-3,
            "A, B, C and the encoder moved {}",
            moved(0..f)
        );
    }

    #[test]
    fn a_held_state_or_output_carries_no_sensitivity() {
        let (p, mut w) = problem();
        // A's first entry large: the first state grows to its bound within each window and
        // the output to the band's edge.
        w[0] = 3.0;
        w[p.layout.c_offset()] = 1.0;
        let run = p.run(&w, true, true);
        let edge = |v: f64| v == BAND.0 as f64 || v == BAND.1 as f64;
        assert!(
            run.rows.iter().any(|(held, _)| edge(*held)),
            "no output held"
        );
        assert!(run.error.is_finite());
        assert_jacobian_matches_finite_differences(&p, &w);
    }

    #[test]
    fn the_normal_equations_are_the_rows_products() {
        let (p, w) = problem();
        let run = p.run(&w, true, true);
        let (jtj, jte) = run.normal.unwrap();
        let measured: Vec<f64> = p
            .windows
            .iter()
            .flat_map(|&[s, l]| (s..s + l).map(|t| p.y[0][t as usize] as f64))
            .collect();
        let n = w.len();
        let (mut a, mut b) = (vec![0.0; n * n], vec![0.0; n]);
        for ((held, r), y) in run.rows.iter().zip(&measured) {
            for i in 0..n {
                b[i] += r[i] * (held - y);
                for j in 0..n {
                    a[i * n + j] += r[i] * r[j];
                }
            }
        }
        let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * y.abs().max(1.0);
        for i in 0..n {
            assert!(close(jte[i], b[i]), "Jᵀe[{i}]: {} against {}", jte[i], b[i]);
            for j in 0..n {
                assert!(close(jtj[(i, j)], a[i * n + j]), "JᵀJ[{i},{j}]");
            }
        }
    }

    #[test]
    fn its_error_is_the_twins_simulation_error() {
        let (p, w) = problem();
        assert_error_is_the_twins(&p, &w);
    }

    #[test]
    fn lm_lowers_the_simulation_error_and_refuses_worse_steps() {
        let (p, w) = problem();
        assert_lm_lowers_the_error(&p, &w);
    }
}
