//! Closed-loop step response of one SCARA joint under discrete PID, and Gaing's W(K) of it:
//! the CPU twin of `shaders/scara_pid.wgsl`.
//!
//! The shader runs one invocation per particle; here L particles run in lock-step, one per lane
//! of `[f32; L]` rows, each lane doing exactly the shader's operations in the shader's order
//! (plants.md §3, §5). The joint is the decoupled model used for tuning:
//! J·q̈ = N·Kt·i − b·q̇, La·di/dt = V − Ra·i − Ke·N·q̇, V = sat(PID(e), ±V_max) held over dtc.

use crate::det_math::{opaque, rcp};

/// The joint and the test, every division already turned into a factor on the host.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PidProblem {
    /// 1/J_eq (link plus reflected gear inertia), 1/(kg m²).
    pub inv_inertia: f32,
    /// N·Kt, N m/A at the joint.
    pub torque_constant: f32,
    /// N²·B_m, N m s/rad at the joint.
    pub damping: f32,
    /// Ke·N, V s/rad at the joint.
    pub back_emf: f32,
    /// Ra, Ω.
    pub resistance: f32,
    /// 1/La, 1/H.
    pub inv_inductance: f32,
    /// Amplifier limit, V.
    pub v_max: f32,
    /// Step amplitude r (from 0), rad.
    pub step: f32,
    /// RK4 step dt, s.
    pub dt: f32,
    /// RK4 steps per controller period.
    pub control_every: u32,
    /// Controller periods simulated (samples − 1).
    pub periods: u32,
    /// dtc, s.
    pub dtc: f32,
    /// 1/dtc.
    pub inv_dtc: f32,
    /// (1 − e^−β), Gaing's weight of Mp + Ess.
    pub w_overshoot: f32,
    /// e^−β, the weight of ts − tr.
    pub w_time: f32,
    /// Derivative filter: D_k = α·D_(k−1) + (1 − α)·Kd·Δe/dtc, α = 1/(1 + N·dtc); 0 = off.
    pub filter_alpha: f32,
    /// 1: conditional integration (anti-windup); 0: none.
    pub anti_windup: u32,
    /// Lower bounds of (Kp, Ki, Kd); a particle is in [0, 1]³ and maps to lb + x·(ub − lb).
    pub gain_min: [f32; 3],
    /// ub − lb.
    pub gain_span: [f32; 3],
}

/// W of a response that diverged or never moved.
pub const W_DEGENERATE: f32 = 1e6;

/// Step-response measures (plants.md §5) and W.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepMetrics {
    /// Overshoot, fraction of the step.
    pub overshoot: f32,
    /// Rise time 10–90 %, s.
    pub rise_time: f32,
    /// Settling time (2 % band), s.
    pub settling_time: f32,
    /// Steady-state error, fraction.
    pub steady_state_error: f32,
    /// Gaing's W(K).
    pub w: f32,
}

/// 1/d for any finite non-zero d: the exponent is split off so [`rcp`] sees [1, 2).
#[inline(always)]
pub fn rcp_any(d: f32) -> f32 {
    let bits = d.to_bits();
    let sign = bits & 0x8000_0000;
    let exponent = (bits >> 23) & 0xFF;
    let mantissa = f32::from_bits((bits & 0x007F_FFFF) | 0x3F80_0000);
    // 2^-(e−127) = bits (254 − e) << 23, valid for biased e in [1, 253].
    let scale = f32::from_bits((254u32.wrapping_sub(exponent)) << 23);
    f32::from_bits(opaque(rcp(mantissa) * scale).to_bits() | sign)
}

/// One joint's state derivative (q̇, q̈, di/dt) at voltage v.
#[inline(always)]
fn derivative(p: &PidProblem, qd: f32, i: f32, v: f32) -> (f32, f32, f32) {
    let qdd = opaque(p.inv_inertia * (opaque(p.torque_constant * i) - opaque(p.damping * qd)));
    let di = opaque(p.inv_inductance * ((v - opaque(p.resistance * i)) - opaque(p.back_emf * qd)));
    (qd, qdd, di)
}

/// The gains of a particle in [0, 1]³.
#[inline(always)]
pub fn gains(p: &PidProblem, x: &[f32]) -> [f32; 3] {
    [0, 1, 2].map(|k| p.gain_min[k] + opaque(x[k] * p.gain_span[k]))
}

/// Simulates L particles (rows of (Kp, Ki, Kd)); returns q at every controller period
/// (periods + 1 rows of L lanes).
pub fn simulate<const L: usize>(p: &PidProblem, k: &[[f32; 3]; L]) -> Vec<[f32; L]> {
    let half = opaque(0.5 * p.dt);
    let sixth = p.dt * (1.0 / 6.0);
    let (mut q, mut qd, mut i) = ([0.0f32; L], [0.0f32; L], [0.0f32; L]);
    let mut e_prev = [0.0f32; L];
    let mut integral = [0.0f32; L];
    let mut d_prev = [0.0f32; L];
    let mut v = [0.0f32; L];
    let mut samples = Vec::with_capacity(p.periods as usize + 1);
    for t in 0..L {
        e_prev[t] = p.step - q[t];
    }
    for _period in 0..p.periods {
        samples.push(q);
        // Discrete PID at dtc, no derivative kick (e_{-1} = e_0), saturated amplifier.
        for t in 0..L {
            let e = p.step - q[t];
            integral[t] += e;
            // Derivative, low-pass filtered when filter_alpha > 0 (0: the raw difference).
            let raw = opaque(opaque(k[t][2] * p.inv_dtc) * (e - e_prev[t]));
            let d = opaque(p.filter_alpha * d_prev[t]) + opaque((1.0 - p.filter_alpha) * raw);
            let mut u = (opaque(k[t][0] * e) + opaque(opaque(k[t][1] * p.dtc) * integral[t])) + d;
            // Conditional integration: a saturated output pushing the same way as the error
            // keeps the integral where it was.
            if p.anti_windup != 0 && u.abs() > p.v_max && opaque(e * u) > 0.0 {
                integral[t] -= e;
                u = (opaque(k[t][0] * e) + opaque(opaque(k[t][1] * p.dtc) * integral[t])) + d;
            }
            v[t] = u.clamp(-p.v_max, p.v_max);
            e_prev[t] = e;
            d_prev[t] = d;
        }
        for _ in 0..p.control_every {
            for t in 0..L {
                let (a1, b1, c1) = derivative(p, qd[t], i[t], v[t]);
                let (a2, b2, c2) =
                    derivative(p, qd[t] + opaque(half * b1), i[t] + opaque(half * c1), v[t]);
                let (a3, b3, c3) =
                    derivative(p, qd[t] + opaque(half * b2), i[t] + opaque(half * c2), v[t]);
                let (a4, b4, c4) =
                    derivative(p, qd[t] + opaque(p.dt * b3), i[t] + opaque(p.dt * c3), v[t]);
                q[t] += opaque(sixth * (((a1 + opaque(2.0 * a2)) + opaque(2.0 * a3)) + a4));
                qd[t] += opaque(sixth * (((b1 + opaque(2.0 * b2)) + opaque(2.0 * b3)) + b4));
                i[t] += opaque(sixth * (((c1 + opaque(2.0 * c2)) + opaque(2.0 * c3)) + c4));
            }
        }
    }
    samples.push(q);
    samples
}

/// Measures of one lane's response `y` (samples at dtc from t = 0) to a step 0 → r, and W.
pub fn step_metrics(p: &PidProblem, y: impl Fn(usize) -> f32, n: usize) -> StepMetrics {
    let degenerate = StepMetrics {
        overshoot: 0.0,
        rise_time: 0.0,
        settling_time: 0.0,
        steady_state_error: 0.0,
        w: W_DEGENERATE,
    };
    let horizon = opaque(p.dtc * (n - 1) as f32);
    let y_f = y(n - 1);
    let amplitude = y_f;
    // Mirror a negative step so the measures below see a rising one.
    let sign = if amplitude < 0.0 { -1.0f32 } else { 1.0 };
    let a = opaque(sign * amplitude);
    // The shader writes !(a > 1e-6) and !(|v| <= limit): the same tests, NaN included.
    if a.is_nan() || a <= 1e-6 {
        return degenerate;
    }
    let limit = opaque(100.0 * a);
    let (mut peak, mut t10, mut t90) = (f32::NEG_INFINITY, -1.0f32, -1.0f32);
    let (lo, hi) = (opaque(0.1 * a), opaque(0.9 * a));
    let band = opaque(0.02 * a);
    let mut last_out = -1i64;
    let mut prev = 0.0f32;
    for s in 0..n {
        let v = opaque(sign * y(s));
        if v.is_nan() || v.abs() > limit {
            return degenerate;
        }
        peak = peak.max(v);
        let t = opaque(p.dtc * s as f32);
        // Linear interpolation to the crossing between samples s − 1 and s.
        if t10 < 0.0 && v >= lo {
            t10 = if s == 0 {
                t
            } else {
                (t - p.dtc) + opaque(opaque((lo - prev) * rcp_any(v - prev)) * p.dtc)
            };
        }
        if t90 < 0.0 && v >= hi {
            t90 = if s == 0 {
                t
            } else {
                (t - p.dtc) + opaque(opaque((hi - prev) * rcp_any(v - prev)) * p.dtc)
            };
        }
        if (v - a).abs() > band {
            last_out = s as i64;
        }
        prev = v;
    }
    let rise_time = if t10 < 0.0 || t90 < 0.0 {
        horizon
    } else {
        t90 - t10
    };
    let settling_time = if last_out < 0 {
        0.0
    } else if last_out as usize >= n - 1 {
        horizon
    } else {
        let s = last_out as usize;
        let (e0, e1) = (
            (opaque(sign * y(s)) - a).abs(),
            (opaque(sign * y(s + 1)) - a).abs(),
        );
        opaque(p.dtc * s as f32) + opaque(opaque((e0 - band) * rcp_any(e0 - e1)) * p.dtc)
    };
    let overshoot = opaque((peak - a) * rcp_any(a)).max(0.0);
    let steady_state_error = opaque((p.step - y_f).abs() * rcp_any(p.step.abs()));
    let w = opaque(p.w_overshoot * (overshoot + steady_state_error))
        + opaque(p.w_time * (settling_time - rise_time));
    StepMetrics {
        overshoot,
        rise_time,
        settling_time,
        steady_state_error,
        w,
    }
}

/// Particles whose step responses [`w_chunk`] simulates at once.
pub const LANES: usize = 16;

/// W of each particle (rows of 3 values in [0, 1]) into `w`, L lanes at a time.
pub fn w_chunk(p: &PidProblem, positions: &[f32], w: &mut [f32]) {
    const L: usize = LANES;
    for (xs, ws) in positions.chunks(3 * L).zip(w.chunks_mut(L)) {
        let mut k = [[0.0f32; 3]; L];
        for (lane, x) in xs.chunks_exact(3).enumerate() {
            k[lane] = gains(p, x);
        }
        let samples = simulate::<L>(p, &k);
        for (lane, out) in ws.iter_mut().enumerate() {
            *out = step_metrics(p, |s| samples[s][lane], samples.len()).w;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rcp_any_inverts_numbers_of_every_size_and_sign() {
        for d in [1e-30f32, 3e-8, 0.37, 1.0, 2.5, 1e6, 3e30, -0.37, -42.0] {
            let r = rcp_any(d);
            assert!((r * d - 1.0).abs() < 1e-6, "{d}: {r}");
        }
    }
}
