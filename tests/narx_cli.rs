//! NARX identification through the real binary on a known nonlinear difference equation.

mod common;

use common::psonn;

/// y(t) = 0.6 y(t−1) − 0.1 y(t−2) + 0.4 tanh(u(t−1)) + 0.1 u(t−2)², u a sum of sines.
fn known_system(n: usize) -> String {
    let u: Vec<f64> = (0..n)
        .map(|t| (t as f64 * 0.37).sin() + 0.5 * (t as f64 * 0.11).cos())
        .collect();
    let mut y = vec![0.0; n];
    for t in 2..n {
        y[t] = 0.6 * y[t - 1] - 0.1 * y[t - 2] + 0.4 * u[t - 1].tanh() + 0.1 * u[t - 2] * u[t - 2];
    }
    let mut s = String::from("u,y\n");
    for t in 0..n {
        s.push_str(&format!("{},{}\n", u[t], y[t]));
    }
    s
}

#[test]
fn narx_reports_one_step_and_free_run_fits_beside_arx() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("system.csv");
    std::fs::write(&data, known_system(300)).unwrap();
    let out = dir.path().join("run");
    let o = psonn()
        .args([
            "train",
            "--backend",
            "cpu",
            "--json",
            "--lags",
            "2,2",
            "--layers",
            "4,8,1",
            "--iterations",
            "1500",
        ])
        .args([
            "--inputs",
            "u",
            "--outputs",
            "y",
            "--range",
            "u=-2:2",
            "--range",
            "y=-1:1.5",
            "--data",
        ])
        .arg(&data)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let narx = &s["narx"];
    assert_eq!(narx["lags"]["inputs"], 2);
    let fit = |model: &str, kind: &str| narx[model][kind][0]["fit_percent"].as_f64().unwrap();
    assert!(
        fit("network", "one_step") > 90.0,
        "network one-step fit {}",
        fit("network", "one_step")
    );
    assert!(
        fit("network", "free_run") > 70.0,
        "network free-run fit {}",
        fit("network", "free_run")
    );
    // The system is nonlinear: ARX cannot be perfect, but it is a sound baseline.
    assert!(fit("arx", "one_step") > 50.0 && fit("arx", "one_step") < 99.99);

    let pred = dir.path().join("pred");
    let o = psonn()
        .args(["predict", "--model"])
        .arg(out.join("model.json"))
        .arg("--data")
        .arg(&data)
        .arg("--out")
        .arg(&pred)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(pred.join("predictions.csv")).unwrap();
    assert_eq!(csv.lines().next(), Some("row,y,y_pred,y_sim"));
    assert_eq!(csv.lines().count(), 1 + 298);
}

#[test]
fn narx_layers_must_match_the_regressors() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("system.csv");
    std::fs::write(&data, known_system(50)).unwrap();
    let o = psonn()
        .args([
            "train",
            "--backend",
            "cpu",
            "--lags",
            "2,2",
            "--layers",
            "2,8,1",
            "--inputs",
            "u",
            "--outputs",
            "y",
            "--data",
        ])
        .arg(&data)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("4 NARX regressors"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}
