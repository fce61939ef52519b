//! PSO–LM (`--method pso-lm`) through the real binary: the same run on any thread count and
//! across a pause, below PSO-NN from the same seed, and its settings checked.

use std::path::Path;

mod common;

use common::psonn;

/// A short PSO–LM run: 300 iterations, polishes at 100 and 200 and at the end, 20 LM epochs
/// each.
const HYBRID: [&str; 10] = [
    "--method",
    "pso-lm",
    "--iterations",
    "300",
    "--polish-every",
    "100",
    "--polish-steps",
    "20",
    "--seed",
    "4",
];

fn train(out: &Path, extra: &[&str]) -> std::process::Output {
    psonn()
        .args(["train", "--quiet", "--backend", "cpu"])
        .args(HYBRID)
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// Exit 2, `message` on stderr, no panic.
fn refused(o: &std::process::Output, message: &str) {
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains(message),
        "expected '{message}' in: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

fn read(p: &Path, f: &str) -> String {
    std::fs::read_to_string(p.join(f)).unwrap()
}

fn summary(p: &Path) -> serde_json::Value {
    serde_json::from_str(&read(p, "summary.json")).unwrap()
}

fn same_run(a: &Path, b: &Path) {
    assert_eq!(read(a, "convergence.csv"), read(b, "convergence.csv"));
    assert_eq!(read(a, "model.json"), read(b, "model.json"));
}

#[test]
fn a_pso_lm_run_is_the_same_on_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let (one, two) = (dir.path().join("one"), dir.path().join("two"));
    assert!(train(&one, &["--threads", "1"]).status.success());
    assert!(train(&two, &["--threads", "2"]).status.success());
    same_run(&one, &two);
    let s = summary(&one);
    assert_eq!(s["method"], "pso-lm");
    assert_eq!(s["config"]["polish"]["every"], 100);
    assert_eq!(s["config"]["lm"]["mu"], 1e-3);
}

#[test]
fn a_paused_pso_lm_run_resumes_to_the_uninterrupted_result() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full");
    assert!(train(&full, &[]).status.success());
    // Paused exactly at a polish (100, before it) and between two (150).
    for stop in ["100", "150"] {
        let sliced = dir.path().join(format!("sliced-{stop}"));
        let o = train(&sliced, &["--stop-after", stop]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(!sliced.join("summary.json").exists());
        let o = psonn()
            .args(["train", "--quiet", "--backend", "cpu"])
            .args(HYBRID)
            .arg("--resume")
            .arg(&sliced)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        same_run(&full, &sliced);
    }
}

#[test]
fn pso_lm_ends_below_pso_nn_from_the_same_seed() {
    let dir = tempfile::tempdir().unwrap();
    let (hybrid, swarm) = (dir.path().join("hybrid"), dir.path().join("swarm"));
    assert!(train(&hybrid, &[]).status.success());
    let o = psonn()
        .args([
            "train",
            "--quiet",
            "--backend",
            "cpu",
            "--iterations",
            "300",
        ])
        .args(["--seed", "4", "--out"])
        .arg(&swarm)
        .output()
        .unwrap();
    assert!(o.status.success());
    let e = |p: &Path| summary(p)["final_e_t"].as_f64().unwrap();
    assert!(
        e(&hybrid) < 0.5 * e(&swarm),
        "PSO-LM {} against PSO {}",
        e(&hybrid),
        e(&swarm)
    );
    // The convergence never rises, polishes included.
    let curve = common::convergence(&hybrid);
    assert_eq!(curve.len(), 301);
    assert!(curve.windows(2).all(|w| w[1] <= w[0]), "{curve:?}");
    assert_eq!(*curve.last().unwrap(), e(&hybrid));
}

#[test]
fn polish_settings_belong_to_pso_lm_and_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x");
    let o = psonn()
        .args(["train", "--quiet", "--polish-every", "10", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    refused(&o, "--polish-every");
    for (flag, value) in [("--polish-particles", "46"), ("--polish-steps", "0")] {
        let o = train(&out, &[flag, value]);
        refused(&o, flag);
    }
}

#[test]
fn pso_lm_on_the_simulation_error_polishes_with_lm_on_that_error() {
    let dir = tempfile::tempdir().unwrap();
    let run = |out: &Path, extra: &[&str]| {
        let o = psonn()
            .args(["train", "--quiet", "--backend", "cpu", "--lags", "1,1"])
            .args([
                "--layers",
                "2,3,1",
                "--fit",
                "simulation",
                "--split",
                "halves",
            ])
            .args([
                "--inputs",
                "theta2_ref",
                "--outputs",
                "theta2",
                "--iterations",
                "200",
            ])
            .args(["--seed", "5", "--out"])
            .arg(out)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        summary(out)
    };
    let polish = [
        "--method",
        "pso-lm",
        "--polish-every",
        "100",
        "--polish-steps",
        "20",
    ];
    let one = dir.path().join("one");
    let hybrid = run(&one, &[&polish[..], &["--threads", "1"]].concat());
    let two = dir.path().join("two");
    run(&two, &[&polish[..], &["--threads", "2"]].concat());
    same_run(&one, &two);
    let swarm = run(&dir.path().join("swarm"), &[]);
    let e = |s: &serde_json::Value| s["final_e_t"].as_f64().unwrap();
    assert_eq!(hybrid["config"]["fit"]["mode"], "simulation");
    assert!(
        e(&hybrid) < e(&swarm),
        "PSO-LM {} against PSO {}",
        e(&hybrid),
        e(&swarm)
    );
}

#[test]
fn pso_lm_defaults_polish_a_static_error_often_and_a_simulation_error_sparingly() {
    let dir = tempfile::tempdir().unwrap();
    let config = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let o = psonn()
            .args(["train", "--quiet", "--backend", "cpu", "--method", "pso-lm"])
            .args(["--iterations", "20", "--seed", "2", "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        summary(&out)["config"].clone()
    };
    let polish = |c: &serde_json::Value| {
        let p = &c["polish"];
        (
            p["every"].clone(),
            p["particles"].clone(),
            p["steps"].clone(),
        )
    };
    let paper = config("paper", &[]);
    assert_eq!(polish(&paper), (250.into(), 5.into(), 250.into()));
    assert_eq!(paper["lm"]["min_gradient"], 0.0);
    let series = [
        "--lags",
        "1,1",
        "--layers",
        "2,3,1",
        "--split",
        "halves",
        "--inputs",
        "theta2_ref",
        "--outputs",
        "theta2",
    ];
    let simulation = config(
        "simulation",
        &[&series[..], &["--fit", "simulation"]].concat(),
    );
    assert_eq!(polish(&simulation), (1000.into(), 2.into(), 500.into()));
    assert_eq!(simulation["lm"]["min_gradient"], 1e-7);
    let one_step = config("one-step", &series);
    assert_eq!(polish(&one_step), polish(&paper));
    let given = config("given", &["--min-gradient", "1e-9"]);
    assert_eq!(given["lm"]["min_gradient"], 1e-9);
}
