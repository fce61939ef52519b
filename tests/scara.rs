//! SCARA PID tuning as a specification: step metrics on analytic fixtures, W of the spec's
//! reference gains on the coupled model, and PSO reaching the spec's W bands.

use psonn::plants::scara::{step_response, PidOptions, ScaraParams};
use psonn_fallback::scara_pid::{step_metrics, PidProblem};

fn problem(dtc: f64, horizon: f64) -> PidProblem {
    ScaraParams::default().pid_problem(0, 1.0, horizon, 1e-4, dtc, 0.7, PidOptions::default())
}

#[test]
fn first_order_fixture_gives_ln9_and_ln50_time_constants() {
    // §5 / §8 check 17: y = 1 − e^(−t/τ): tr = τ ln 9, ts = τ ln 50, Mp = 0.
    let (tau, dtc, horizon) = (0.2, 1e-3, 3.0);
    let p = problem(dtc, horizon);
    let n = (horizon / dtc) as usize + 1;
    let m = step_metrics(&p, |s| (1.0 - (-(s as f64 * dtc) / tau).exp()) as f32, n);
    assert!(
        (m.rise_time as f64 - tau * 9f64.ln()).abs() < 2e-3,
        "tr {}",
        m.rise_time
    );
    // ts is measured against the window's final value, which is 1 − e^(−15) here.
    assert!(
        (m.settling_time as f64 - tau * 50f64.ln()).abs() < 2e-3,
        "ts {}",
        m.settling_time
    );
    assert_eq!(m.overshoot, 0.0);
    assert!(m.steady_state_error < 1e-5);
}

#[test]
fn second_order_fixture_overshoots_by_the_closed_form() {
    // ζ = 0.5: Mp = exp(−πζ/√(1 − ζ²)) = 0.16303.
    let (zeta, wn, dtc, horizon) = (0.5f64, 10.0f64, 1e-3, 3.0);
    let p = problem(dtc, horizon);
    let n = (horizon / dtc) as usize + 1;
    let wd = wn * (1.0 - zeta * zeta).sqrt();
    let y = |t: f64| {
        1.0 - (-zeta * wn * t).exp()
            * ((wd * t).cos() + zeta / (1.0 - zeta * zeta).sqrt() * (wd * t).sin())
    };
    let m = step_metrics(&p, |s| y(s as f64 * dtc) as f32, n);
    assert!((m.overshoot - 0.16303).abs() < 1e-3, "Mp {}", m.overshoot);
}

#[test]
fn a_response_that_never_moves_is_degenerate() {
    let p = problem(1e-3, 1.0);
    assert_eq!(
        step_metrics(&p, |_| 0.0, 1001).w,
        psonn_fallback::scara_pid::W_DEGENERATE
    );
    assert_eq!(
        step_metrics(&p, |s| if s > 500 { f32::NAN } else { 0.5 }, 1001).w,
        psonn_fallback::scara_pid::W_DEGENERATE
    );
}

#[test]
fn reference_gains_on_the_coupled_model_score_the_specs_w() {
    // plants.md §3.3 [V]: PID (150, 5, 5) on joint 1, both joints stepping, coupled: W = 0.674.
    let p = ScaraParams::default();
    let y = step_response(
        &p,
        [[150.0, 5.0, 5.0], [300.0, 10.0, 10.0]],
        [1.0, 1.0],
        true,
        3.0,
        1e-4,
        1e-3,
        PidOptions::default(),
    );
    let pr = problem(1e-3, 3.0);
    let m = step_metrics(&pr, |s| y[s][0] as f32, y.len());
    assert!((m.overshoot - 0.229).abs() < 0.01, "Mp {}", m.overshoot);
    assert!((m.rise_time - 0.291).abs() < 0.01, "tr {}", m.rise_time);
    assert!(
        (m.settling_time - 1.408).abs() < 0.03,
        "ts {}",
        m.settling_time
    );
    assert!((m.w - 0.674).abs() < 0.02, "W {}", m.w);
    let m2 = step_metrics(
        &ScaraParams::default().pid_problem(1, 1.0, 3.0, 1e-4, 1e-3, 0.7, PidOptions::default()),
        |s| y[s][1] as f32,
        y.len(),
    );
    assert!((m2.w - 1.263).abs() < 0.03, "joint 2 W {}", m2.w);
}

#[test]
fn the_twin_simulation_matches_the_f64_decoupled_model() {
    let p = ScaraParams::default();
    let pr = p.pid_problem(0, 1.0, 1.0, 1e-4, 1e-3, 0.7, PidOptions::default());
    let lanes = psonn_fallback::scara_pid::simulate::<1>(&pr, &[[150.0, 5.0, 5.0]]);
    let y = step_response(
        &p,
        [[150.0, 5.0, 5.0], [0.0; 3]],
        [1.0, 0.0],
        false,
        1.0,
        1e-4,
        1e-3,
        PidOptions::default(),
    );
    let worst = lanes
        .iter()
        .zip(&y)
        .map(|(a, b)| (a[0] as f64 - b[0]).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-4, "f32 twin vs f64 model: {worst} rad");
}

fn small_tune(seed: u64) -> Vec<psonn::studies::scara_tuning::JointTuning> {
    let mut cfg = psonn::studies::scara_tuning::TuneConfig {
        seed,
        ..Default::default()
    };
    cfg.pso.particles = 12;
    cfg.pso.iterations = 25;
    let backend = psonn::backend::cpu::CpuBackend::new(2).unwrap();
    psonn::studies::scara_tuning::tune(&cfg, &backend, &mut |_, _, _| {}).unwrap()
}

#[test]
fn a_small_pso_reaches_the_specs_w_bands_with_monotone_history() {
    // §8 check 19: W_best,1 < 0.2 and W_best,2 < 0.4 (12 particles, 25 iterations).
    let r = small_tune(1);
    assert!(r[0].w_tuning < 0.2, "joint 1 W {}", r[0].w_tuning);
    assert!(r[1].w_tuning < 0.4, "joint 2 W {}", r[1].w_tuning);
    for j in &r {
        assert!(
            j.history.windows(2).all(|w| w[1] <= w[0]),
            "joint {} history rose",
            j.joint
        );
        assert!(
            j.pso.w < j.baseline.w,
            "joint {}: PSO {} vs hand-tuned {}",
            j.joint,
            j.pso.w,
            j.baseline.w
        );
    }
}

#[test]
fn the_same_seed_tunes_the_same_gains() {
    let (a, b) = (small_tune(4), small_tune(4));
    assert_eq!(a[0].gains, b[0].gains);
    assert_eq!(a[1].history, b[1].history);
}
