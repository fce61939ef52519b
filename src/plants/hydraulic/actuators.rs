//! Valve and actuator models (Merritt 1967; Jelali & Kroll 2003), plants.md §1.

/// sat(u, a) = min(max(u, −a), a).
pub fn sat(u: f64, a: f64) -> f64 {
    u.clamp(-a, a)
}

/// Regularised signed square root Δp/(Δp² + δ²)^¼ (plants.md §0.2): sign(Δp)·√|Δp| for
/// |Δp| ≫ δ, with a finite slope δ^(−½) at 0 instead of the orifice law's infinite one.
pub fn ssqrt(dp: f64, delta: f64) -> f64 {
    dp / (dp * dp + delta * delta).sqrt().sqrt()
}

/// Load flow of a critically centred, matched, symmetric 4-way servo valve (§1.1):
/// Q_L = K_v·x_v·ssqrt(P_s − sgn(x_v)·P_L), m³/s, with x_v ∈ [−1, 1] the normalised spool.
pub fn load_flow(k_v: f64, x_v: f64, p_s: f64, p_l: f64, delta: f64) -> f64 {
    let sign = if x_v > 0.0 {
        1.0
    } else if x_v < 0.0 {
        -1.0
    } else {
        0.0
    };
    k_v * x_v * ssqrt(p_s - sign * p_l, delta)
}

/// Valve coefficient K_v = Q_n/√Δp_n from a rating (flow Q_n in m³/s at total drop Δp_n in Pa).
pub fn valve_coefficient(q_n: f64, dp_n: f64) -> f64 {
    q_n / dp_n.sqrt()
}

/// Hydraulic natural frequency √(4β_e·D²/(V_t·J)) of an actuator of displacement (or area) D
/// against inertia (or mass) J, rad/s (§1.5).
pub fn natural_frequency(beta_e: f64, displacement: f64, v_t: f64, inertia: f64) -> f64 {
    (4.0 * beta_e * displacement * displacement / (v_t * inertia)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    const DELTA: f64 = 1e4;

    fn k_v() -> f64 {
        valve_coefficient(30.0 / 60_000.0, 7e6)
    }

    #[test]
    fn rated_flow_scales_with_the_square_root_of_supply() {
        // plants.md §8 check 1: 30 l/min at 70 bar gives 39.28 l/min at 120 bar, P_L = 0.
        let q = load_flow(k_v(), 1.0, 12e6, 0.0, DELTA) * 60_000.0;
        assert!((q - 39.28).abs() < 0.01, "{q} l/min");
    }

    #[test]
    fn no_flow_against_full_load_or_with_a_closed_valve() {
        assert!(load_flow(k_v(), 1.0, 12e6, 12e6, DELTA).abs() < 1e-15);
        assert_eq!(load_flow(k_v(), 0.0, 12e6, 3e6, DELTA), 0.0);
    }

    #[test]
    fn flow_is_odd_in_spool_and_load_together() {
        for (x, p) in [(0.3, 2e6), (0.9, -5e6), (0.01, 1e6)] {
            let a = load_flow(k_v(), x, 12e6, p, DELTA);
            let b = load_flow(k_v(), -x, 12e6, -p, DELTA);
            assert!((a + b).abs() < 1e-18, "{a} vs {b}");
        }
    }

    #[test]
    fn regularised_root_has_a_finite_slope_at_zero() {
        let slope = ssqrt(1e-3, DELTA) / 1e-3;
        assert!((slope - 0.01).abs() < 1e-6);
        assert!((ssqrt(1e8, DELTA) - 1e4).abs() < 1e-2);
    }
}
