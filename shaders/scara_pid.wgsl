// scara_pid.wgsl: closed-loop step response of one SCARA joint under discrete PID, and
// Gaing's W(K) of it, for every particle. CPU twin: fallback/src/scara_pid.rs.
// Prepended: det_math.wgsl.
//
// Bindings (group 0):
//   0 uniform  PidParams (PidProblem of the twin)
//   1 storage  positions: this chunk's particles x 3 in [0, 1], gains = gain_min + x * gain_span
//              (read)
//   2 storage  samples: this chunk's particles x (periods + 1) joint angles at every dtc
//              (read_write)
//   3 storage  w: W(K) per particle of the batch, this chunk's from first_particle (read_write)
// Shape: one invocation per particle, 64 per workgroup, 2-D grid.
// Invariants: the twin's operations in the twin's order; division only by rcp_any.

const W_DEGENERATE: f32 = 1e6;

struct PidParams {
    particles: u32,
    control_every: u32,
    periods: u32,
    zero: u32,
    inv_inertia: f32,
    torque_constant: f32,
    damping: f32,
    back_emf: f32,
    resistance: f32,
    inv_inductance: f32,
    v_max: f32,
    step: f32,
    dt: f32,
    dtc: f32,
    inv_dtc: f32,
    w_overshoot: f32,
    w_time: f32,
    filter_alpha: f32,
    anti_windup: u32,
    first_particle: u32,
    gain_min: vec4<f32>,
    gain_span: vec4<f32>,
}

@group(0) @binding(0) var<uniform> params: PidParams;
@group(0) @binding(1) var<storage, read> positions: array<f32>;
@group(0) @binding(2) var<storage, read_write> samples: array<f32>;
@group(0) @binding(3) var<storage, read_write> w: array<f32>;

fn opaque_zero() -> u32 {
    return params.zero;
}

fn rcp_any(d: f32) -> f32 {
    let bits = bitcast<u32>(d);
    let sign = bits & 0x80000000u;
    let exponent = (bits >> 23u) & 0xFFu;
    let mantissa = bitcast<f32>((bits & 0x007FFFFFu) | 0x3F800000u);
    let scale = bitcast<f32>((254u - exponent) << 23u);
    return bitcast<f32>(bitcast<u32>(opaque(det_rcp(mantissa) * scale)) | sign);
}

// (q', q'', i') at voltage v.
fn derivative(qd: f32, i: f32, v: f32) -> vec3<f32> {
    let qdd = opaque(params.inv_inertia * (opaque(params.torque_constant * i) - opaque(params.damping * qd)));
    let di = opaque(params.inv_inductance * ((v - opaque(params.resistance * i)) - opaque(params.back_emf * qd)));
    return vec3<f32>(qd, qdd, di);
}

@compute @workgroup_size(64)
fn scara_pid(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let particle = gid.x + gid.y * nwg.x * 64u;
    if particle >= params.particles {
        return;
    }
    let kp = params.gain_min.x + opaque(positions[particle * 3u] * params.gain_span.x);
    let ki = params.gain_min.y + opaque(positions[particle * 3u + 1u] * params.gain_span.y);
    let kd = params.gain_min.z + opaque(positions[particle * 3u + 2u] * params.gain_span.z);
    let n = params.periods + 1u;
    let base = particle * n;
    let half = opaque(0.5 * params.dt);
    let sixth = params.dt * (1.0 / 6.0);
    var q = 0.0;
    var qd = 0.0;
    var i = 0.0;
    var e_prev = params.step - q;
    var integral = 0.0;
    var d_prev = 0.0;
    for (var period = 0u; period < params.periods; period++) {
        samples[base + period] = q;
        let e = params.step - q;
        integral = integral + e;
        let raw = opaque(opaque(kd * params.inv_dtc) * (e - e_prev));
        let d = opaque(params.filter_alpha * d_prev) + opaque((1.0 - params.filter_alpha) * raw);
        var u = (opaque(kp * e) + opaque(opaque(ki * params.dtc) * integral)) + d;
        if params.anti_windup != 0u && abs(u) > params.v_max && opaque(e * u) > 0.0 {
            integral = integral - e;
            u = (opaque(kp * e) + opaque(opaque(ki * params.dtc) * integral)) + d;
        }
        let v = clamp(u, -params.v_max, params.v_max);
        e_prev = e;
        d_prev = d;
        for (var s = 0u; s < params.control_every; s++) {
            let k1 = derivative(qd, i, v);
            let k2 = derivative(qd + opaque(half * k1.y), i + opaque(half * k1.z), v);
            let k3 = derivative(qd + opaque(half * k2.y), i + opaque(half * k2.z), v);
            let k4 = derivative(qd + opaque(params.dt * k3.y), i + opaque(params.dt * k3.z), v);
            q = q + opaque(sixth * (((k1.x + opaque(2.0 * k2.x)) + opaque(2.0 * k3.x)) + k4.x));
            qd = qd + opaque(sixth * (((k1.y + opaque(2.0 * k2.y)) + opaque(2.0 * k3.y)) + k4.y));
            i = i + opaque(sixth * (((k1.z + opaque(2.0 * k2.z)) + opaque(2.0 * k3.z)) + k4.z));
        }
    }
    samples[base + params.periods] = q;

    // Step metrics (plants.md section 5) and W.
    let horizon = opaque(params.dtc * f32(n - 1u));
    let y_f = samples[base + n - 1u];
    let sign = select(1.0, -1.0, y_f < 0.0);
    let a = opaque(sign * y_f);
    if !(a > 1e-6) {
        w[params.first_particle + particle] = W_DEGENERATE;
        return;
    }
    let limit = opaque(100.0 * a);
    var peak = -3.4028235e38;
    var t10 = -1.0;
    var t90 = -1.0;
    let lo = opaque(0.1 * a);
    let hi = opaque(0.9 * a);
    let band = opaque(0.02 * a);
    var last_out = -1;
    var prev = 0.0;
    for (var s = 0u; s < n; s++) {
        let v = opaque(sign * samples[base + s]);
        if !(abs(v) <= limit) {
            w[params.first_particle + particle] = W_DEGENERATE;
            return;
        }
        peak = max(peak, v);
        let t = opaque(params.dtc * f32(s));
        if t10 < 0.0 && v >= lo {
            t10 = select((t - params.dtc) + opaque(opaque((lo - prev) * rcp_any(v - prev)) * params.dtc), t, s == 0u);
        }
        if t90 < 0.0 && v >= hi {
            t90 = select((t - params.dtc) + opaque(opaque((hi - prev) * rcp_any(v - prev)) * params.dtc), t, s == 0u);
        }
        if abs(v - a) > band {
            last_out = i32(s);
        }
        prev = v;
    }
    var rise = horizon;
    if t10 >= 0.0 && t90 >= 0.0 {
        rise = t90 - t10;
    }
    var settle = 0.0;
    if last_out >= 0 {
        let so = u32(last_out);
        if so >= n - 1u {
            settle = horizon;
        } else {
            let e0 = abs(opaque(sign * samples[base + so]) - a);
            let e1 = abs(opaque(sign * samples[base + so + 1u]) - a);
            settle = opaque(params.dtc * f32(so)) + opaque(opaque((e0 - band) * rcp_any(e0 - e1)) * params.dtc);
        }
    }
    let overshoot = max(opaque((peak - a) * rcp_any(a)), 0.0);
    let ess = opaque(abs(params.step - y_f) * rcp_any(abs(params.step)));
    w[params.first_particle + particle] = opaque(params.w_overshoot * (overshoot + ess)) + opaque(params.w_time * (settle - rise));
}
