//! Plant B: a 2-link SCARA in the horizontal plane with armature-controlled DC motors and
//! gearboxes (plants.md §3), discrete PID per joint, and its PSO tuning problem.
//!
//! State x = [q1, q2, q̇1, q̇2, i1, i2] (rad, rad/s, A). No gravity (vertical joint axes).

use psonn_fallback::scara_pid::PidProblem;

/// Table I of the SCARA paper plus the choices of plants.md §3.1 (\[C\] marked there).
#[derive(Clone, Debug, PartialEq)]
pub struct ScaraParams {
    /// Link masses, kg \[P\].
    pub m: [f64; 2],
    /// Link inertias about their proximal joint axes, kg m² [P value, C reading].
    pub j: [f64; 2],
    /// Link lengths, m \[C\].
    pub r: [f64; 2],
    /// Centre-of-mass distances, m [C: half the lengths].
    pub lc: [f64; 2],
    /// Back-EMF constant, V s/rad \[P\].
    pub ke: f64,
    /// Torque constant, N m/A \[P\].
    pub kt: f64,
    /// Armature resistance, Ω \[P\].
    pub ra: f64,
    /// Armature inductance, H \[P\].
    pub la: f64,
    /// Gear ratios \[P\].
    pub n: [f64; 2],
    /// Motor-side inertias (rotor included), kg m² [P value, C reading].
    pub jg: [f64; 2],
    /// Motor-side viscous friction, N m s/rad \[C\].
    pub bm: [f64; 2],
    /// Amplifier saturation, V \[C\].
    pub v_max: f64,
}

impl Default for ScaraParams {
    fn default() -> Self {
        Self {
            m: [1.90, 0.93],
            j: [0.0980, 0.0115],
            r: [0.40, 0.20],
            lc: [0.20, 0.10],
            ke: 0.047,
            kt: 0.047,
            ra: 3.5,
            la: 1.3e-3,
            n: [90.0, 220.0],
            jg: [0.0002, 0.0005],
            bm: [0.0, 0.0],
            v_max: 24.0,
        }
    }
}

/// PID gains (Kp V/rad, Ki V/(rad s), Kd V s/rad).
pub type Gains = [f64; 3];

/// PID options (plants.md §3.3): none by default.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PidOptions {
    /// Derivative filter bandwidth N, rad/s (D low-passed with α = 1/(1 + N·dtc)).
    pub derivative_filter: Option<f64>,
    /// Conditional integration while the amplifier saturates in the error's direction.
    pub anti_windup: bool,
}

impl PidOptions {
    /// The filter coefficient α at controller period `dtc` (0: no filter).
    pub fn alpha(&self, dtc: f64) -> f64 {
        self.derivative_filter
            .map_or(0.0, |n| 1.0 / (1.0 + n * dtc))
    }
}

/// Plant state, see the module docs.
pub type State = [f64; 6];

impl ScaraParams {
    /// Link mass matrix M(q2) (§3.2).
    pub fn mass_matrix(&self, q2: f64) -> [[f64; 2]; 2] {
        let c = self.m[1] * self.r[0] * self.lc[1] * q2.cos();
        let m11 = self.j[0] + self.j[1] + self.m[1] * self.r[0] * self.r[0] + 2.0 * c;
        let m12 = self.j[1] + c;
        [[m11, m12], [m12, self.j[1]]]
    }

    /// h = m2·r1·lc2·sin q2.
    pub fn h(&self, q2: f64) -> f64 {
        self.m[1] * self.r[0] * self.lc[1] * q2.sin()
    }

    /// Christoffel-form C(q, q̇).
    pub fn coriolis_matrix(&self, q2: f64, qd: [f64; 2]) -> [[f64; 2]; 2] {
        let h = self.h(q2);
        [[-h * qd[1], -h * (qd[0] + qd[1])], [h * qd[0], 0.0]]
    }

    /// Reflected gear inertia N²·Jg of joint k.
    pub fn reflected(&self, k: usize) -> f64 {
        self.n[k] * self.n[k] * self.jg[k]
    }

    /// ẋ at voltages `v`; `coupled` false drops the link coupling and uses each joint's
    /// worst-case inertia (q2 = 0), the tuning model.
    pub fn derivative(&self, x: &State, v: [f64; 2], coupled: bool) -> State {
        let qd = [x[2], x[3]];
        let torque = [0, 1]
            .map(|k| self.n[k] * self.kt * x[4 + k] - self.n[k] * self.n[k] * self.bm[k] * qd[k]);
        let qdd = if coupled {
            let mut m = self.mass_matrix(x[1]);
            m[0][0] += self.reflected(0);
            m[1][1] += self.reflected(1);
            let h = self.h(x[1]);
            let c = [
                -h * (2.0 * qd[0] * qd[1] + qd[1] * qd[1]),
                h * qd[0] * qd[0],
            ];
            let rhs = [torque[0] - c[0], torque[1] - c[1]];
            // Cramer's rule on the 2 × 2 system.
            let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
            [
                (rhs[0] * m[1][1] - m[0][1] * rhs[1]) / det,
                (m[0][0] * rhs[1] - m[1][0] * rhs[0]) / det,
            ]
        } else {
            [0, 1].map(|k| torque[k] / self.decoupled_inertia(k))
        };
        let di =
            [0, 1].map(|k| (v[k] - self.ra * x[4 + k] - self.ke * self.n[k] * qd[k]) / self.la);
        [qd[0], qd[1], qdd[0], qdd[1], di[0], di[1]]
    }

    /// Joint k's inertia in the decoupled model: M_kk(q2 = 0) + N²·Jg.
    pub fn decoupled_inertia(&self, k: usize) -> f64 {
        self.mass_matrix(0.0)[k][k] + self.reflected(k)
    }

    /// Links' kinetic energy ½ q̇ᵀ M q̇, J.
    pub fn link_energy(&self, x: &State) -> f64 {
        let m = self.mass_matrix(x[1]);
        0.5 * (m[0][0] * x[2] * x[2] + 2.0 * m[0][1] * x[2] * x[3] + m[1][1] * x[3] * x[3])
    }

    /// Links, reflected inertia and inductance: the total stored energy, J.
    pub fn total_energy(&self, x: &State) -> f64 {
        self.link_energy(x)
            + 0.5 * (self.reflected(0) * x[2] * x[2] + self.reflected(1) * x[3] * x[3])
            + 0.5 * self.la * (x[4] * x[4] + x[5] * x[5])
    }

    /// The PSO-PID problem for joint k (decoupled): a step of `step` rad over `horizon` s, RK4 at
    /// `dt`, PID at `dtc`, W with β, gains in [0, 500] × [0, 500] × [0, 50] (plants.md §3.3).
    #[expect(
        clippy::too_many_arguments,
        reason = "the test's every setting, each documented"
    )]
    pub fn pid_problem(
        &self,
        k: usize,
        step: f64,
        horizon: f64,
        dt: f64,
        dtc: f64,
        beta: f64,
        options: PidOptions,
    ) -> PidProblem {
        let control_every = (dtc / dt).round() as u32;
        PidProblem {
            inv_inertia: (1.0 / self.decoupled_inertia(k)) as f32,
            torque_constant: (self.n[k] * self.kt) as f32,
            damping: (self.n[k] * self.n[k] * self.bm[k]) as f32,
            back_emf: (self.ke * self.n[k]) as f32,
            resistance: self.ra as f32,
            inv_inductance: (1.0 / self.la) as f32,
            v_max: self.v_max as f32,
            step: step as f32,
            dt: dt as f32,
            control_every,
            periods: (horizon / dtc).round() as u32,
            dtc: dtc as f32,
            inv_dtc: (1.0 / dtc) as f32,
            w_overshoot: (1.0 - (-beta).exp()) as f32,
            w_time: (-beta).exp() as f32,
            filter_alpha: options.alpha(dtc) as f32,
            anti_windup: options.anti_windup as u32,
            gain_min: [0.0, 0.0, 0.0],
            gain_span: [500.0, 500.0, 50.0],
        }
    }
}

/// Step responses of both joints (steps `step[k]` from 0) under PID `gains[k]`, RK4 at `dt`, PID
/// at `dtc` (ZOH, no derivative kick, saturated ±V_max): q1, q2 every dtc.
#[expect(
    clippy::too_many_arguments,
    reason = "the test's every setting, each documented"
)]
pub fn step_response(
    p: &ScaraParams,
    gains: [Gains; 2],
    step: [f64; 2],
    coupled: bool,
    horizon: f64,
    dt: f64,
    dtc: f64,
    options: PidOptions,
) -> Vec<[f64; 2]> {
    let every = (dtc / dt).round() as usize;
    let periods = (horizon / dtc).round() as usize;
    let mut x: State = [0.0; 6];
    let mut e_prev = step;
    let mut integral = [0.0; 2];
    let mut d_prev = [0.0; 2];
    let alpha = options.alpha(dtc);
    let mut out = Vec::with_capacity(periods + 1);
    for _ in 0..periods {
        out.push([x[0], x[1]]);
        let mut v = [0.0; 2];
        for k in 0..2 {
            let e = step[k] - x[k];
            integral[k] += e;
            let g = gains[k];
            let d = alpha * d_prev[k] + (1.0 - alpha) * g[2] * (e - e_prev[k]) / dtc;
            let mut u = g[0] * e + g[1] * dtc * integral[k] + d;
            if options.anti_windup && u.abs() > p.v_max && e * u > 0.0 {
                integral[k] -= e;
                u = g[0] * e + g[1] * dtc * integral[k] + d;
            }
            v[k] = u.clamp(-p.v_max, p.v_max);
            e_prev[k] = e;
            d_prev[k] = d;
        }
        for _ in 0..every {
            x = super::rk4::step(|s| p.derivative(s, v, coupled), &x, dt);
        }
    }
    out.push([x[0], x[1]]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plants::rk4;

    #[test]
    fn mass_matrix_is_symmetric_positive_definite() {
        // §8 check 13.
        let p = ScaraParams::default();
        for i in 0..=100 {
            let q2 = -std::f64::consts::PI + i as f64 * std::f64::consts::PI / 50.0;
            let m = p.mass_matrix(q2);
            assert_eq!(m[0][1], m[1][0]);
            assert!(
                m[0][0] > 0.0 && m[0][0] * m[1][1] - m[0][1] * m[1][0] > 0.0,
                "q2 = {q2}"
            );
        }
    }

    #[test]
    fn m_dot_minus_two_c_is_skew_symmetric() {
        // §8 check 13: xᵀ(Ṁ − 2C)x = 0.
        let p = ScaraParams::default();
        for (q2, qd, x) in [
            (0.3, [1.0, -2.0], [0.5, 0.7]),
            (-2.0, [0.1, 3.0], [-1.0, 2.0]),
            (1.1, [-0.4, 0.9], [3.0, -0.2]),
        ] {
            let h = p.h(q2);
            let md = [[-2.0 * h * qd[1], -h * qd[1]], [-h * qd[1], 0.0]];
            let c = p.coriolis_matrix(q2, qd);
            let s = |i: usize, j: usize| md[i][j] - 2.0 * c[i][j];
            let quad =
                x[0] * (s(0, 0) * x[0] + s(0, 1) * x[1]) + x[1] * (s(1, 0) * x[0] + s(1, 1) * x[1]);
            assert!(quad.abs() < 1e-12, "{quad}");
        }
    }

    #[test]
    fn link_energy_is_conserved_without_actuators() {
        // §8 check 14: links only (no motors, no reflected inertia), 2 s.
        let p = ScaraParams {
            jg: [0.0, 0.0],
            n: [1.0, 1.0],
            kt: 0.0,
            ke: 0.0,
            ..Default::default()
        };
        let mut x: State = [0.0, 0.5, 1.0, -0.7, 0.0, 0.0];
        let e0 = p.link_energy(&x);
        for _ in 0..20_000 {
            x = rk4::step(|s| p.derivative(s, [0.0, 0.0], true), &x, 1e-4);
        }
        let drift = (p.link_energy(&x) - e0).abs() / e0;
        assert!(drift < 1e-9, "drift {drift}");
    }

    #[test]
    fn back_emf_brakes_a_coasting_arm() {
        // §8 check 15: zero volts from a non-zero speed, the stored energy never rises.
        let p = ScaraParams::default();
        let mut x: State = [0.0, 0.3, 2.0, -1.0, 0.0, 0.0];
        let mut last = p.total_energy(&x);
        for _ in 0..10_000 {
            x = rk4::step(|s| p.derivative(s, [0.0, 0.0], true), &x, 1e-4);
            let e = p.total_energy(&x);
            assert!(e <= last + 1e-12, "energy rose {last} → {e}");
            last = e;
        }
        assert!(last < 0.5 * p.total_energy(&[0.0, 0.3, 2.0, -1.0, 0.0, 0.0]));
    }

    #[test]
    fn full_voltage_reaches_no_load_speed_and_stall_current() {
        // §8 check 16.
        let p = ScaraParams::default();
        let mut x: State = [0.0; 6];
        let first = rk4::step(|s| p.derivative(s, [24.0, 24.0], false), &x, 1e-5);
        for _ in 0..100_000 {
            x = rk4::step(|s| p.derivative(s, [24.0, 24.0], false), &x, 1e-4);
        }
        for (k, want) in [(0, 5.674), (1, 2.321)] {
            assert!(
                (x[2 + k] - want).abs() / want < 0.005,
                "joint {k}: {} rad/s",
                x[2 + k]
            );
        }
        // At stall (q̇ = 0) the current settles at V/Ra; check it with the joints held.
        let held = ScaraParams {
            jg: [1e9, 1e9],
            ..Default::default()
        };
        let mut y: State = [0.0; 6];
        for _ in 0..100 {
            y = rk4::step(|s| held.derivative(s, [24.0, 24.0], false), &y, 1e-4);
        }
        assert!((y[4] - 24.0 / 3.5).abs() < 1e-3, "stall current {}", y[4]);
        assert!(first[4] > 0.0);
    }
}
