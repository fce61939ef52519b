//! `psonn simulate press` and `psonn tune press` through the real binary.

mod common;

use common::{psonn, refused};

#[test]
fn simulate_press_compares_casff_with_the_bare_cascade() {
    let dir = tempfile::tempdir().unwrap();
    let o = psonn()
        .args([
            "simulate",
            "press",
            "--profile",
            "pendulum",
            "--json",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s[0]["control"], "casff");
    assert_eq!(s[1]["control"], "cascade");
    let ram = |k: usize| s[k]["ram_error_rms_mm"].as_f64().unwrap();
    assert!(
        ram(0) < 0.1 * ram(1),
        "CasFF {} mm vs cascade {} mm",
        ram(0),
        ram(1)
    );
    assert!(s[0]["peak_current"].as_f64().unwrap() < 135.0);
    for f in [
        "press-casff.csv",
        "position-casff.svg",
        "velocity-casff.png",
        "current-cascade.svg",
        "summary.json",
    ] {
        assert!(dir.path().join(f).exists(), "{f}");
    }
    let csv = std::fs::read_to_string(dir.path().join("press-casff.csv")).unwrap();
    assert!(
        csv.starts_with("t,x_ref_mm,x_mm,v_ref_mm_s,v_mm_s,theta_ref,theta,current_a,voltage_v\n")
    );
}

#[test]
fn simulate_press_refuses_bad_profiles_and_loads() {
    let dir = tempfile::tempdir().unwrap();
    let knots = dir.path().join("ram.csv");
    std::fs::write(&knots, "t,x\n0,0\n1,250\n").unwrap();
    let o = psonn()
        .args(["simulate", "press", "--profile"])
        .arg(&knots)
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("ram.csv:3: x = 250 mm is outside the stroke")
    );
    refused(
        psonn().args(["simulate", "press", "--load-tons", "-5"]),
        "--load-tons",
    );
}

#[test]
fn tune_press_improves_on_the_hand_tuned_cascade() {
    let dir = tempfile::tempdir().unwrap();
    let o = psonn()
        .args([
            "tune",
            "press",
            "--particles",
            "6",
            "--iterations",
            "4",
            "--json",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let history = s["history"].as_array().unwrap();
    assert_eq!(history.len(), 5);
    assert!(history.windows(2).all(|w| w[1].as_f64() <= w[0].as_f64()));
    assert!(dir.path().join("convergence.svg").exists());
}

#[test]
fn a_press_tune_on_a_gpu_backend_runs_on_the_cpu_and_says_so() {
    let Some(_) = common::skips::gpu_adapter("press tune on a GPU backend") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let o = psonn()
        .args(["tune", "press", "--backend", "gpu", "--particles", "6"])
        .args(["--iterations", "4", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("servo-press cascade has no GPU kernel; its swarm runs on the CPU backend"),
        "{stderr}"
    );
}
