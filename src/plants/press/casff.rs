//! Cascade control of the servo press (plants.md §4.4): position P, velocity PI, current PI with
//! saturation and conditional-integration anti-windup, and the feed-forward terms (velocity,
//! torque from the inverse dynamics with a load estimate, back-EMF): CasFF. The same cascade
//! without feed-forward is the baseline.

use serde::Serialize;

use super::motion::Motion;
use super::PressParams;
use crate::plants::rk4;

/// Loop gains.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct CascadeGains {
    /// Position loop, 1/s.
    pub k_pp: f64,
    /// Velocity loop proportional, A s/rad.
    pub k_pv: f64,
    /// Velocity loop integral, A/rad.
    pub k_iv: f64,
    /// Current loop proportional, V/A.
    pub k_pi: f64,
    /// Current loop integral, V/(A s).
    pub k_ii: f64,
}

impl CascadeGains {
    /// The spec's hand-tuned gains: current loop at 2π·1 kHz, velocity at 2π·50 Hz
    /// (J_m,nom = 0.0283 kg m²), position 50 s⁻¹.
    pub fn hand_tuned(p: &PressParams) -> Self {
        let wci = 2.0 * std::f64::consts::PI * 1000.0;
        let wcv = 2.0 * std::f64::consts::PI * 50.0;
        let k_pv = 0.0283 * wcv / p.k_t;
        Self {
            k_pp: 50.0,
            k_pv,
            k_iv: k_pv * wcv / 5.0,
            k_pi: p.inductance * wci,
            k_ii: p.resistance * wci,
        }
    }
}

/// Which controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Control {
    /// Cascade with velocity, torque and back-EMF feed-forward.
    Casff,
    /// The same cascade without feed-forward.
    Cascade,
}

/// A run's settings.
#[derive(Clone, Debug, PartialEq)]
pub struct PressRun {
    /// The motion.
    pub motion: Motion,
    /// The controller.
    pub control: Control,
    /// Its gains.
    pub gains: CascadeGains,
    /// Simulated time, s.
    pub horizon: f64,
    /// RK4 and controller step, s.
    pub dt: f64,
    /// Errors, peaks and energy are measured from this time on (a start-up transient
    /// excluded), s.
    pub measure_from: f64,
    /// Samples kept every this many steps for the time series.
    pub record_every: usize,
}

/// One recorded sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PressSample {
    /// Time, s.
    pub t: f64,
    /// Desired ram position, mm.
    pub x_ref: f64,
    /// Ram position, mm.
    pub x: f64,
    /// Desired ram velocity, mm/s.
    pub v_ref: f64,
    /// Ram velocity, mm/s.
    pub v: f64,
    /// Desired crank angle, rad.
    pub theta_ref: f64,
    /// Crank angle, rad.
    pub theta: f64,
    /// Motor current, A.
    pub current: f64,
    /// Motor voltage, V.
    pub voltage: f64,
}

/// What a run measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PressResult {
    /// Controller.
    pub control: Control,
    /// Ram position error RMS, mm.
    pub ram_error_rms_mm: f64,
    /// Ram position error max, mm.
    pub ram_error_max_mm: f64,
    /// Crank angle error RMS, rad.
    pub crank_error_rms_rad: f64,
    /// Crank angle error max, rad.
    pub crank_error_max_rad: f64,
    /// Peak |i|, A.
    pub peak_current: f64,
    /// Peak |v|, V.
    pub peak_voltage: f64,
    /// Electrical energy ∫ v·i dt per stroke, J.
    pub energy_per_stroke_j: f64,
    /// The time series.
    #[serde(skip)]
    pub samples: Vec<PressSample>,
}

/// Runs the press under `run` and measures it.
///
/// One multi-rate loop (RK4 steps, the controller at its period, the recorder at its own, the
/// measures accumulated on the way, `docs/plants.md` §0.1 and §4.4): its integer step counters
/// and the controller's state are shared by every part, so it stays one function.
pub fn simulate(p: &PressParams, run: &PressRun) -> PressResult {
    let g = run.gains;
    let ff = run.control == Control::Casff;
    let steps = (run.horizon / run.dt).round() as usize;
    let (th0, _, _) = run.motion.at(p, 0.0);
    let mut x = [th0, 0.0, 0.0];
    let (mut int_w, mut int_i) = (0.0, 0.0);
    let (mut sq_ram, mut max_ram, mut sq_crank, mut max_crank, mut count) =
        (0.0, 0.0f64, 0.0, 0.0f64, 0usize);
    let (mut peak_i, mut peak_v, mut energy) = (0.0f64, 0.0f64, 0.0);
    let mut samples = Vec::new();
    for k in 0..=steps {
        let t = k as f64 * run.dt;
        let (th_d, w_d, a_d) = run.motion.at(p, t);
        let (theta, w, i) = (x[0], x[1], x[2]);
        // Position P with velocity feed-forward (motor side).
        let w_ref = g.k_pp * p.n * (th_d - theta) + if ff { p.n * w_d } else { 0.0 };
        let e_w = w_ref - p.n * w;
        // Torque feed-forward from the inverse dynamics at the desired motion, load estimated
        // by the load model at the desired position.
        let i_ff = if ff {
            (p.inertia(th_d) * a_d
                + 0.5 * p.inertia_slope(th_d) * w_d * w_d
                + p.gravity_torque(th_d)
                + p.load_force(th_d, w_d) * p.dx(th_d)
                + p.b_c * w_d)
                / (p.eta * p.n * p.k_t)
        } else {
            0.0
        };
        let mut i_ref = g.k_pv * e_w + g.k_iv * (int_w + e_w * run.dt) + i_ff;
        if i_ref.abs() <= p.i_max || i_ref.signum() != e_w.signum() {
            int_w += e_w * run.dt;
        }
        i_ref = g.k_pv * e_w + g.k_iv * int_w + i_ff;
        let i_ref = i_ref.clamp(-p.i_max, p.i_max);
        let e_i = i_ref - i;
        let emf = if ff { p.k_t * p.n * w } else { 0.0 };
        let v_try = g.k_pi * e_i + g.k_ii * (int_i + e_i * run.dt) + emf;
        if v_try.abs() <= p.v_max || v_try.signum() != e_i.signum() {
            int_i += e_i * run.dt;
        }
        let v = (g.k_pi * e_i + g.k_ii * int_i + emf).clamp(-p.v_max, p.v_max);
        if t >= run.measure_from {
            let ram_err = (p.x(theta) - run.motion.ram_position(p, t)) * 1000.0;
            let crank_err = theta - th_d;
            sq_ram += ram_err * ram_err;
            sq_crank += crank_err * crank_err;
            max_ram = max_ram.max(ram_err.abs());
            max_crank = max_crank.max(crank_err.abs());
            count += 1;
            peak_i = peak_i.max(i.abs());
            peak_v = peak_v.max(v.abs());
        }
        if k % run.record_every == 0 {
            samples.push(PressSample {
                t,
                x_ref: run.motion.ram_position(p, t) * 1000.0,
                x: p.x(theta) * 1000.0,
                v_ref: p.dx(th_d) * w_d * 1000.0,
                v: p.dx(theta) * w * 1000.0,
                theta_ref: th_d,
                theta,
                current: i,
                voltage: v,
            });
        }
        if k < steps {
            if t >= run.measure_from {
                energy += v * i * run.dt;
            }
            x = rk4::step(|s| p.derivative(s, v, true), &x, run.dt);
        }
    }
    let n = count.max(1) as f64;
    PressResult {
        control: run.control,
        ram_error_rms_mm: (sq_ram / n).sqrt(),
        ram_error_max_mm: max_ram,
        crank_error_rms_rad: (sq_crank / n).sqrt(),
        crank_error_max_rad: max_crank,
        peak_current: peak_i,
        peak_voltage: peak_v,
        energy_per_stroke_j: energy / ((run.horizon - run.measure_from) / run.motion.stroke_time()),
        samples,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(motion: Motion, control: Control, horizon: f64, from: f64) -> PressRun {
        PressRun {
            motion,
            control,
            gains: CascadeGains::hand_tuned(&PressParams::default()),
            horizon,
            dt: 5e-5,
            measure_from: from,
            record_every: 100,
        }
    }

    #[test]
    fn constant_speed_tracks_the_crank_within_a_milliradian() {
        // §8 check 26: 30 spm, crank error < 1e-3 rad (after the 1 s start-up).
        let p = PressParams {
            load: 0.0,
            ..Default::default()
        };
        let r = simulate(
            &p,
            &run(Motion::Conventional { spm: 30.0 }, Control::Casff, 3.0, 1.0),
        );
        assert!(
            r.crank_error_max_rad < 1e-3,
            "crank error {}",
            r.crank_error_max_rad
        );
    }

    #[test]
    fn the_full_load_stays_within_the_current_limit() {
        // §8 check 26: pendulum T = 2 s with 50 t: peak |i| < I_max.
        let p = PressParams::default();
        let r = simulate(
            &p,
            &run(Motion::Pendulum { period: 2.0 }, Control::Casff, 2.0, 0.0),
        );
        assert!(r.peak_current < p.i_max, "peak current {}", r.peak_current);
        assert!(
            r.peak_current > 30.0,
            "the load should show: {}",
            r.peak_current
        );
        assert!(
            r.crank_error_max_rad < 0.014f64.to_radians() * 3.0,
            "crank error {}",
            r.crank_error_max_rad
        );
    }

    #[test]
    fn feed_forward_tracks_better_than_the_bare_cascade() {
        let p = PressParams::default();
        let a = simulate(
            &p,
            &run(Motion::Pendulum { period: 2.0 }, Control::Casff, 2.0, 0.0),
        );
        let b = simulate(
            &p,
            &run(Motion::Pendulum { period: 2.0 }, Control::Cascade, 2.0, 0.0),
        );
        assert!(
            a.ram_error_rms_mm < b.ram_error_rms_mm,
            "{} vs {}",
            a.ram_error_rms_mm,
            b.ram_error_rms_mm
        );
    }
}
