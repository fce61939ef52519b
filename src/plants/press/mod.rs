//! Plant C: a 50-ton servo crank press (plants.md §4). A slider-crank with variable effective
//! inertia J(θ), gravity, a forming load near bottom dead centre, driven through a 1:52
//! reduction by a servo motor with current dynamics.
//!
//! Crank angle θ (rad) is 0 at top dead centre; x (m) is the ram's displacement down from TDC.
//! State [θ, θ̇, i] (rad, rad/s, A). Its motions are in [`motion`], its controllers in [`casff`].

pub mod casff;
pub mod motion;

/// Gravity, m/s².
pub const G: f64 = 9.81;
/// Newtons per metric ton-force.
pub const TON: f64 = 9806.65;

/// Table III and the choices of plants.md §4.1 (\[C\] marked there).
#[derive(Clone, Debug, PartialEq)]
pub struct PressParams {
    /// Crank mass, kg \[P\].
    pub m_c: f64,
    /// Crank inertia about its CoM, kg m² [P value, C reading].
    pub j_c: f64,
    /// Crank radius, m \[P\].
    pub r: f64,
    /// Crank CoM offset (pin side), m \[P\].
    pub r_c: f64,
    /// Rod mass, kg \[P\].
    pub m_r: f64,
    /// Rod inertia about its CoM, kg m² \[P\].
    pub j_r: f64,
    /// Rod length, m \[P\].
    pub l: f64,
    /// Rod CoM from the crank-pin end, m [P / C].
    pub l_c: f64,
    /// Ram mass, kg \[P\].
    pub m_s: f64,
    /// Pinion shaft inertia, kg m² \[P\].
    pub j_p: f64,
    /// Motor rotor inertia, kg m² \[P\].
    pub j_mot: f64,
    /// Gear unit inertia (motor side), kg m² \[P\].
    pub j_gu: f64,
    /// Total ratio n (ω_m = n·θ̇) \[P\].
    pub n: f64,
    /// Pinion-to-crank ratio n2 [C: 52 = 10 × 5.2].
    pub n2: f64,
    /// Torque and back-EMF constant, N m/A = V s/rad \[C\].
    pub k_t: f64,
    /// Winding resistance, Ω \[C\].
    pub resistance: f64,
    /// Winding inductance, H \[C\].
    pub inductance: f64,
    /// Current limit, A \[C\].
    pub i_max: f64,
    /// Voltage limit, V \[C\].
    pub v_max: f64,
    /// Crank viscous friction, N m s/rad \[C\].
    pub b_c: f64,
    /// Drive efficiency \[C\].
    pub eta: f64,
    /// Forming load, N (50 t) \[P\].
    pub load: f64,
    /// Ram position where the load starts rising, m \[C\].
    pub load_start: f64,
    /// Distance over which it rises to full, m \[C\].
    pub load_rise: f64,
}

impl Default for PressParams {
    fn default() -> Self {
        Self {
            m_c: 307.70,
            j_c: 8.39,
            r: 0.1,
            r_c: 0.028,
            m_r: 117.59,
            j_r: 4.97,
            l: 0.7,
            l_c: 0.205,
            m_s: 186.30,
            j_p: 0.08,
            j_mot: 0.014,
            j_gu: 0.0096,
            n: 52.0,
            n2: 5.2,
            k_t: 2.0,
            resistance: 0.10,
            inductance: 2.0e-3,
            i_max: 135.0,
            v_max: 560.0,
            b_c: 0.0,
            eta: 1.0,
            load: 50.0 * TON,
            load_start: 0.197,
            load_rise: 1e-3,
        }
    }
}

/// Step of the central differences for J'(θ) and V'(θ), rad.
const H: f64 = 1e-6;

impl PressParams {
    fn s(&self, theta: f64) -> f64 {
        (self.l * self.l - (self.r * theta.sin()).powi(2)).sqrt()
    }

    /// Ram displacement below TDC, m.
    pub fn x(&self, theta: f64) -> f64 {
        self.r * (1.0 - theta.cos()) + self.s(theta) - self.l
    }

    /// dx/dθ, m/rad.
    pub fn dx(&self, theta: f64) -> f64 {
        self.r * theta.sin() * (1.0 - self.r * theta.cos() / self.s(theta))
    }

    /// Inverse kinematics on the downstroke: θ ∈ [0, π] for x ∈ [0, 2r].
    pub fn inverse(&self, x: f64) -> f64 {
        let h = self.l - self.r + x;
        ((self.l * self.l - self.r * self.r - h * h) / (2.0 * self.r * h))
            .clamp(-1.0, 1.0)
            .acos()
    }

    /// Reflected drive inertia n²(J_mot + J_gu) + n2²·J_p, kg m² at the crank.
    pub fn drive_inertia(&self) -> f64 {
        self.n * self.n * (self.j_mot + self.j_gu) + self.n2 * self.n2 * self.j_p
    }

    /// Mechanism inertia at the crank, J(θ) − J_drive, kg m².
    pub fn mechanism_inertia(&self, theta: f64) -> f64 {
        let k = self.l_c / self.l;
        let s = self.s(theta);
        let dx = self.dx(theta);
        let (grx, gry) = (
            (1.0 - k) * self.r * theta.cos(),
            -(1.0 - k) * self.r * theta.sin() - k * dx,
        );
        let phi = self.r * theta.cos() / s;
        self.j_c
            + self.m_c * self.r_c * self.r_c
            + self.m_r * (grx * grx + gry * gry)
            + self.j_r * phi * phi
            + self.m_s * dx * dx
    }

    /// Effective inertia J(θ) at the crank, kg m².
    pub fn inertia(&self, theta: f64) -> f64 {
        self.drive_inertia() + self.mechanism_inertia(theta)
    }

    /// dJ/dθ by central difference.
    pub fn inertia_slope(&self, theta: f64) -> f64 {
        (self.inertia(theta + H) - self.inertia(theta - H)) / (2.0 * H)
    }

    /// Potential energy V(θ), J (heights measured up; the ram hangs below the crank axis).
    pub fn potential(&self, theta: f64) -> f64 {
        let k = self.l_c / self.l;
        let y_b = self.r * theta.cos() - self.s(theta);
        G * (self.m_c * self.r_c * theta.cos()
            + self.m_r * ((1.0 - k) * self.r * theta.cos() + k * y_b)
            + self.m_s * y_b)
    }

    /// dV/dθ by central difference, N m.
    pub fn gravity_torque(&self, theta: f64) -> f64 {
        (self.potential(theta + H) - self.potential(theta - H)) / (2.0 * H)
    }

    /// Forming load on the ram, N: rising over `load_rise` from `load_start`, on the downstroke.
    pub fn load_force(&self, theta: f64, theta_dot: f64) -> f64 {
        if self.dx(theta) * theta_dot < 0.0 {
            return 0.0;
        }
        self.load * ((self.x(theta) - self.load_start) / self.load_rise).clamp(0.0, 1.0)
    }

    /// [θ̇, θ̈, di/dt] at voltage v; `motor` false removes the motor torque (i ignored).
    pub fn derivative(&self, x: &[f64; 3], v: f64, motor: bool) -> [f64; 3] {
        let [theta, w, i] = *x;
        let torque = if motor {
            self.eta * self.n * self.k_t * i
        } else {
            0.0
        };
        let rhs = torque
            - self.load_force(theta, w) * self.dx(theta)
            - self.b_c * w
            - 0.5 * self.inertia_slope(theta) * w * w
            - self.gravity_torque(theta);
        let di = (v - self.resistance * i - self.k_t * self.n * w) / self.inductance;
        [w, rhs / self.inertia(theta), if motor { di } else { 0.0 }]
    }

    /// Kinetic plus potential energy of the mechanism and drive, J.
    pub fn energy(&self, x: &[f64; 3]) -> f64 {
        0.5 * self.inertia(x[0]) * x[1] * x[1] + self.potential(x[0])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plants::rk4;
    use std::f64::consts::PI;

    #[test]
    fn kinematics_identities_hold() {
        // §8 check 20.
        let p = PressParams::default();
        assert!(p.x(0.0).abs() < 1e-12);
        assert!((p.x(PI) - 0.2).abs() < 1e-12);
        for i in 0..=360 {
            let t = i as f64 * PI / 180.0;
            let x = p.x(t);
            assert!((-1e-15..=0.2 + 1e-15).contains(&x));
            assert!((p.x(2.0 * PI - t) - x).abs() < 1e-12);
            let numeric = (p.x(t + 1e-6) - p.x(t - 1e-6)) / 2e-6;
            assert!((numeric - p.dx(t)).abs() < 1e-7, "x' at {t}");
        }
    }

    #[test]
    fn inverse_kinematics_round_trips_on_the_downstroke() {
        // §8 check 21.
        let p = PressParams::default();
        for i in 0..=1000 {
            let t = i as f64 * PI / 1000.0;
            assert!((p.inverse(p.x(t)) - t).abs() < 1e-6, "θ = {t}");
        }
    }

    #[test]
    fn effective_inertia_is_positive_even_periodic_and_in_the_specs_band() {
        // §8 check 22: mechanism part ∈ [9.321, 11.713] kg m² (±0.1 %).
        let p = PressParams::default();
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for i in 0..=3600 {
            let t = i as f64 * PI / 1800.0;
            let j = p.inertia(t);
            assert!(j > 0.0);
            assert!(
                (p.inertia(-t) - j).abs() < 1e-12 && (p.inertia(t + 2.0 * PI) - j).abs() < 1e-9
            );
            let m = p.mechanism_inertia(t);
            (lo, hi) = (lo.min(m), hi.max(m));
        }
        assert!((lo - 9.321).abs() < 0.001 * 9.321, "min {lo}");
        assert!((hi - 11.713).abs() < 0.001 * 11.713, "max {hi}");
    }

    #[test]
    fn gravity_torque_vanishes_at_the_dead_centres() {
        // §8 check 23.
        let p = PressParams::default();
        assert!(p.gravity_torque(0.0).abs() < 1e-6 && p.gravity_torque(PI).abs() < 1e-6);
        let max = (0..3600)
            .map(|i| p.gravity_torque(i as f64 * PI / 1800.0).abs())
            .fold(0.0, f64::max);
        assert!((max - 384.0).abs() < 5.0, "max gravity torque {max}");
    }

    #[test]
    fn energy_is_conserved_without_motor_load_or_friction() {
        // §8 check 24: i ≡ 0, F_L = 0, B_c = 0, 2 s: drift < 1e-6 of the kinetic energy.
        let p = PressParams {
            load: 0.0,
            ..Default::default()
        };
        let mut x = [0.3, 2.0, 0.0];
        let kinetic = 0.5 * p.inertia(x[0]) * x[1] * x[1];
        let e0 = p.energy(&x);
        for _ in 0..40_000 {
            x = rk4::step(|s| p.derivative(s, 0.0, false), &x, 5e-5);
        }
        let drift = (p.energy(&x) - e0).abs() / kinetic;
        assert!(drift < 1e-6, "drift {drift}");
    }

    #[test]
    fn constant_voltage_without_load_reaches_v_over_ke() {
        // §8 check 25.
        let p = PressParams {
            load: 0.0,
            ..Default::default()
        };
        let mut x = [0.0, 0.0, 0.0];
        for _ in 0..200_000 {
            x = rk4::step(|s| p.derivative(s, 200.0, true), &x, 5e-5);
        }
        // Gravity makes the speed ripple slightly about the no-load value.
        let motor = x[1] * p.n;
        assert!(
            (motor - 200.0 / p.k_t).abs() / 100.0 < 0.01,
            "ω_m = {motor}"
        );
    }
}
