//! Plant A: the ARTISAN electro-hydraulic robot in RP mode (plants.md §2). Elevation θ (= θ2,
//! rad, from horizontal, up positive) by a rotary vane actuator, reach d (= L2, m, elevation
//! axis to tool point) by a cylinder, each behind a servo valve, under proportional position
//! loops.
//!
//! State x = [θ, θ̇, d, ḋ, P_L1, P_L2, x_v1, x_v2] (rad, rad/s, m, m/s, Pa, Pa, –, –).

pub mod actuators;
pub mod datasets;
pub mod recording;
pub mod trajectory;

use actuators::{load_flow, sat, ssqrt, valve_coefficient};

/// Gravity, m/s².
pub const G: f64 = 9.81;

/// Every parameter of the plant. Defaults are plants.md §2.2 (\[P\] values from the paper's
/// Table II; \[C\] choices where the papers are silent, each a field so it can be changed).
#[derive(Clone, Debug, PartialEq)]
pub struct ArtisanParams {
    /// Link-1 (elevation body) mass, kg \[P\].
    pub m1: f64,
    /// Link-1 CoM distance along the arm, m [P value, C reading].
    pub r1: f64,
    /// Link-1 CoM offset perpendicular to the arm, m [P value, C reading].
    pub s1: f64,
    /// Link-1 centroidal inertia, kg m² [P value, C reading].
    pub j1: f64,
    /// Boom mass, kg \[P\].
    pub m2: f64,
    /// Tool point to boom CoM, m [P value, C reading].
    pub s2: f64,
    /// Boom centroidal inertia, kg m² [P value, C reading].
    pub j2: f64,
    /// Supply pressure, Pa [C: 0.85 × 22 kW / 95 l/min].
    pub p_s: f64,
    /// Effective bulk modulus, Pa \[C\].
    pub beta_e: f64,
    /// Valve coefficient of each valve, m³/(s·√Pa) [C: 30 l/min at 70 bar].
    pub k_v: f64,
    /// Spool time constant, s \[C\].
    pub tau_v: f64,
    /// Regularisation δ of the orifice root, Pa \[C\].
    pub delta: f64,
    /// Vane displacement, m³/rad \[C\].
    pub d_m: f64,
    /// Elevation trapped volume, m³ \[C\].
    pub v_t1: f64,
    /// Elevation leakage, m³/(s·Pa) \[C\].
    pub c_tm: f64,
    /// Elevation viscous friction, N m s/rad \[C\].
    pub b1: f64,
    /// Elevation Coulomb friction, N m [C, 0 by default].
    pub t_c1: f64,
    /// Piston area, m² [C: 50/28 mm bore/rod].
    pub a_p: f64,
    /// Reach trapped volume, m³ \[C\].
    pub v_t2: f64,
    /// Reach leakage, m³/(s·Pa) \[C\].
    pub c_tp: f64,
    /// Reach viscous friction, N s/m \[C\].
    pub b2: f64,
    /// Reach Coulomb friction, N [C, 0 by default].
    pub f_c2: f64,
    /// Velocity scale of the smooth Coulomb friction, m/s or rad/s \[C\].
    pub v_eps: f64,
    /// Elevation loop gain, per rad (6 s⁻¹ loop gain) \[C\].
    pub k_theta: f64,
    /// Reach loop gain, per m (20 s⁻¹ loop gain) \[C\].
    pub k_l: f64,
}

impl Default for ArtisanParams {
    fn default() -> Self {
        let p_s: f64 = 12e6;
        let k_v = valve_coefficient(30.0 / 60_000.0, 7e6);
        let d_m = 2.0e-4;
        let a_p = std::f64::consts::PI / 4.0 * (0.05f64.powi(2) - 0.028f64.powi(2));
        Self {
            m1: 49.0,
            r1: 0.280,
            s1: 0.007,
            j1: 1.95,
            m2: 50.0,
            s2: 0.400,
            j2: 6.8,
            p_s,
            beta_e: 1.0e9,
            k_v,
            tau_v: 3e-3,
            delta: 1e4,
            d_m,
            v_t1: 1.2e-3,
            c_tm: 2e-12,
            b1: 500.0,
            t_c1: 0.0,
            a_p,
            v_t2: a_p * 0.85 + 2.0 * 1e-4,
            c_tp: 1e-12,
            b2: 3000.0,
            f_c2: 0.0,
            v_eps: 1e-3,
            k_theta: 6.0 / (k_v * p_s.sqrt() / d_m),
            k_l: 20.0 / (k_v * p_s.sqrt() / a_p),
        }
    }
}

/// Plant state, see the module docs.
pub type State = [f64; 8];

impl ArtisanParams {
    /// Elevation inertia M11(d) = J1 + M1(R1² + S1²) + J2 + M2(d − S2)², kg m².
    pub fn m11(&self, d: f64) -> f64 {
        self.j1
            + self.m1 * (self.r1 * self.r1 + self.s1 * self.s1)
            + self.j2
            + self.m2 * (d - self.s2).powi(2)
    }

    /// Gravity torque on the elevation axis, N m.
    pub fn g1(&self, theta: f64, d: f64) -> f64 {
        G * (self.m1 * (self.r1 * theta.cos() - self.s1 * theta.sin())
            + self.m2 * (d - self.s2) * theta.cos())
    }

    /// Gravity force along the boom, N.
    pub fn g2(&self, theta: f64) -> f64 {
        self.m2 * G * theta.sin()
    }

    /// Potential energy V, J.
    pub fn potential(&self, theta: f64, d: f64) -> f64 {
        G * (self.m1 * (self.r1 * theta.sin() + self.s1 * theta.cos())
            + self.m2 * (d - self.s2) * theta.sin())
    }

    /// Kinetic plus potential energy of the arm, J.
    pub fn mechanical_energy(&self, x: &State) -> f64 {
        0.5 * self.m11(x[2]) * x[1] * x[1]
            + 0.5 * self.m2 * x[3] * x[3]
            + self.potential(x[0], x[2])
    }

    /// Rest at (θ, d) with the static-equilibrium load pressures (§2.5).
    pub fn at_rest(&self, theta: f64, d: f64) -> State {
        [
            theta,
            0.0,
            d,
            0.0,
            self.g1(theta, d) / self.d_m,
            self.g2(theta) / self.a_p,
            0.0,
            0.0,
        ]
    }

    /// Arm dynamics for actuator torque and force (Lagrangian, §2.3): (θ̈, d̈).
    pub fn arm_acceleration(&self, x: &State, torque: f64, force: f64) -> (f64, f64) {
        let [theta, w, d, v, ..] = *x;
        let friction1 = self.b1 * w + self.t_c1 * (w / self.v_eps).tanh();
        let friction2 = self.b2 * v + self.f_c2 * (v / self.v_eps).tanh();
        let theta_dd =
            (torque - friction1 - 2.0 * self.m2 * (d - self.s2) * v * w - self.g1(theta, d))
                / self.m11(d);
        let d_dd = (force - friction2 + self.m2 * (d - self.s2) * w * w - self.g2(theta)) / self.m2;
        (theta_dd, d_dd)
    }

    /// ẋ for valve commands `u` (normalised currents, saturated at ±1).
    pub fn derivative(&self, x: &State, u: [f64; 2]) -> State {
        let [_, w, _, v, p1, p2, xv1, xv2] = *x;
        let (theta_dd, d_dd) = self.arm_acceleration(x, self.d_m * p1, self.a_p * p2);
        let q1 = load_flow(self.k_v, xv1, self.p_s, p1, self.delta);
        let q2 = load_flow(self.k_v, xv2, self.p_s, p2, self.delta);
        [
            w,
            theta_dd,
            v,
            d_dd,
            4.0 * self.beta_e / self.v_t1 * (q1 - self.d_m * w - self.c_tm * p1),
            4.0 * self.beta_e / self.v_t2 * (q2 - self.a_p * v - self.c_tp * p2),
            (sat(u[0], 1.0) - xv1) / self.tau_v,
            (sat(u[1], 1.0) - xv2) / self.tau_v,
        ]
    }

    /// The proportional position loops of §2.4: valve commands for references (rad, m).
    pub fn controller(&self, reference: (f64, f64), x: &State) -> [f64; 2] {
        [
            self.k_theta * (reference.0 - x[0]),
            self.k_l * (reference.1 - x[2]),
        ]
    }

    /// Closed-form steady droop of the elevation loop at (θ, d) under P control with leakage,
    /// rad (§2.4): P_L* = G1/D_m, x_v* = C_tm·P_L*/(K_v·√(P_s − P_L*)), e* = x_v*/Kθ.
    pub fn elevation_droop(&self, theta: f64, d: f64) -> f64 {
        let p = self.g1(theta, d) / self.d_m;
        let xv = self.c_tm * p / (self.k_v * ssqrt(self.p_s - p, self.delta));
        xv / self.k_theta
    }
}

/// Forward kinematics in the vertical plane (eq. 7 with θ0 = 0): (x, z) of the tool, m.
pub fn forward_kinematics(theta: f64, d: f64) -> (f64, f64) {
    (d * theta.cos(), d * theta.sin())
}

/// Inverse kinematics: (θ, d) for a tool point (x, z).
pub fn inverse_kinematics(x: f64, z: f64) -> (f64, f64) {
    (z.atan2(x), x.hypot(z))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plants::hydraulic::actuators::natural_frequency;
    use crate::plants::rk4;

    fn run(
        p: &ArtisanParams,
        mut x: State,
        u: impl Fn(&State) -> [f64; 2],
        seconds: f64,
        dt: f64,
    ) -> State {
        for _ in 0..(seconds / dt).round() as usize {
            let ui = u(&x);
            x = rk4::step(|s| p.derivative(s, ui), &x, dt);
        }
        x
    }

    #[test]
    fn arm_energy_is_conserved_without_friction_and_actuators() {
        // §8 check 5: mechanics only, 0.5 s at dt = 1e-4.
        let p = ArtisanParams {
            b1: 0.0,
            b2: 0.0,
            ..Default::default()
        };
        let mut x: State = [0.1, 0.2, 1.0, 0.05, 0.0, 0.0, 0.0, 0.0];
        let e0 = p.mechanical_energy(&x);
        for _ in 0..5000 {
            x = rk4::step(
                |s| {
                    let (a, b) = p.arm_acceleration(s, 0.0, 0.0);
                    [s[1], a, s[3], b, 0.0, 0.0, 0.0, 0.0]
                },
                &x,
                1e-4,
            );
        }
        let drift = (p.mechanical_energy(&x) - e0).abs() / e0.abs();
        assert!(drift < 1e-8, "relative drift {drift}");
    }

    #[test]
    fn gravity_equilibrium_holds_at_rest() {
        // §8 check 6: τ = G1, F = G2 at rest keeps the state at rest.
        let p = ArtisanParams::default();
        let (t0, d0) = (0.15, 1.2);
        let (a, b) = p.arm_acceleration(
            &[t0, 0.0, d0, 0.0, 0.0, 0.0, 0.0, 0.0],
            p.g1(t0, d0),
            p.g2(t0),
        );
        assert!(a.abs() < 1e-12 && b.abs() < 1e-12, "{a} {b}");
    }

    #[test]
    fn static_hold_with_a_closed_valve_stays_at_rest() {
        // §8 check 3: P_L preset to G/D_m, x_v = 0, no leakage: |Δθ| < 1e-9 after 1 s.
        let p = ArtisanParams {
            c_tm: 0.0,
            c_tp: 0.0,
            ..Default::default()
        };
        let x0 = p.at_rest(0.1, 1.1);
        let x = run(&p, x0, |_| [0.0, 0.0], 1.0, 1e-4);
        assert!((x[0] - x0[0]).abs() < 1e-9 && (x[2] - x0[2]).abs() < 1e-9);
    }

    #[test]
    fn closed_valve_oscillates_at_the_hydraulic_natural_frequency() {
        // §8 check 2: x_v ≡ 0, no leakage or friction, the reach locked: ω_h = 89.1 rad/s at d = 0.69.
        let p = ArtisanParams {
            c_tm: 0.0,
            b1: 0.0,
            s1: 0.0,
            ..Default::default()
        };
        let d = 0.69;
        let omega = natural_frequency(p.beta_e, p.d_m, p.v_t1, p.m11(d));
        assert!((omega - 89.1).abs() < 0.1, "ω_h {omega}");
        // Simulate the elevation axis alone about equilibrium and count zero crossings.
        let mut x = p.at_rest(0.0, d);
        x[1] = 0.01;
        let (dt, mut crossings, mut last, mut first_t, mut last_t) = (1e-5, 0, x[1], 0.0, 0.0);
        for i in 0..50_000 {
            x = rk4::step(
                |s| {
                    let mut ds = p.derivative(s, [0.0, 0.0]);
                    ds[2] = 0.0;
                    ds[3] = 0.0;
                    ds[5] = 0.0;
                    ds
                },
                &x,
                dt,
            );
            if last > 0.0 && x[1] <= 0.0 {
                crossings += 1;
                let t = i as f64 * dt;
                if crossings == 1 {
                    first_t = t;
                }
                last_t = t;
            }
            last = x[1];
        }
        let period = (last_t - first_t) / (crossings - 1) as f64;
        let measured = 2.0 * std::f64::consts::PI / period;
        assert!(
            (measured - omega).abs() / omega < 0.01,
            "measured {measured} vs {omega}"
        );
    }

    #[test]
    fn droop_at_full_reach_matches_the_closed_form() {
        // §8 check 7: 0.393° droop at (0°, 1.54 m) within 2 %, and no limit cycle.
        let p = ArtisanParams::default();
        let want = p.elevation_droop(0.0, 1.54).to_degrees();
        assert!((want - 0.393).abs() < 0.005, "closed form {want}");
        let mut x = p.at_rest(0.0, 1.54);
        let mut tail = Vec::new();
        let dt = 1e-4;
        let mut u = [0.0; 2];
        for i in 0..80_000 {
            if i % 10 == 0 {
                u = p.controller((0.0, 1.54), &x);
            }
            x = rk4::step(|s| p.derivative(s, u), &x, dt);
            if i >= 60_000 && i % 10 == 0 {
                tail.push(x[0].to_degrees());
            }
        }
        let mean = tail.iter().sum::<f64>() / tail.len() as f64;
        let std = (tail.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / tail.len() as f64).sqrt();
        assert!(
            ((-mean) - want).abs() / want < 0.02,
            "droop {} vs {want}",
            -mean
        );
        assert!(std < 1e-6, "limit cycle: std {std}°");
    }

    #[test]
    fn too_high_a_gain_limit_cycles() {
        // §8 check 4: K_vel = 16 s⁻¹ at d = 1.54 does not settle (std > 1e-4° over the last 2 s).
        let base = ArtisanParams::default();
        let p = ArtisanParams {
            k_theta: 16.0 / (base.k_v * base.p_s.sqrt() / base.d_m),
            ..base
        };
        let mut x = p.at_rest(0.0, 1.54);
        x[0] = 0.01;
        let mut tail = Vec::new();
        let mut u = [0.0; 2];
        for i in 0..80_000 {
            if i % 10 == 0 {
                u = p.controller((0.0, 1.54), &x);
            }
            x = rk4::step(|s| p.derivative(s, u), &x, 1e-4);
            if i >= 60_000 && i % 10 == 0 {
                tail.push(x[0].to_degrees());
            }
        }
        let mean = tail.iter().sum::<f64>() / tail.len() as f64;
        let std = (tail.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / tail.len() as f64).sqrt();
        assert!(std > 1e-4, "std {std}° should show a limit cycle");
    }

    #[test]
    fn inverse_kinematics_inverts_forward_kinematics() {
        for (t, d) in [(0.0, 1.0), (0.3, 0.7), (-0.31, 1.54)] {
            let (x, z) = forward_kinematics(t, d);
            let (t2, d2) = inverse_kinematics(x, z);
            assert!((t - t2).abs() < 1e-12 && (d - d2).abs() < 1e-12);
        }
    }
}
