//! `psonn simulate hydraulic` and `psonn reproduce` end to end through the real binary, with
//! small iteration counts.

mod common;

use common::{psonn, refused};

#[test]
fn simulate_writes_the_papers_columns_and_sizes() {
    let dir = tempfile::tempdir().unwrap();
    for (trajectory, rows) in [("arbitrary", 120), ("circle", 240)] {
        let output = psonn()
            .args([
                "simulate",
                "hydraulic",
                "--trajectory",
                trajectory,
                "--json",
                "--out",
            ])
            .arg(dir.path())
            .output()
            .unwrap();
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        let text = std::fs::read_to_string(dir.path().join(format!("{trajectory}.csv"))).unwrap();
        let mut lines = text.lines();
        assert_eq!(
            lines.next(),
            Some("k,t,theta2_ref,l2_ref,theta2,l2,in1,in2,out1,out2,split")
        );
        assert_eq!(lines.count(), rows);
        let s: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
        assert_eq!(s["samples"], rows);
    }
}

#[test]
fn a_simulated_file_trains_like_the_builtin_set() {
    let dir = tempfile::tempdir().unwrap();
    psonn()
        .args(["simulate", "hydraulic", "--quiet", "--out"])
        .arg(dir.path())
        .assert()
        .success();
    let data = dir.path().join("arbitrary.csv").display().to_string();
    let summary = |args: &[&str]| -> serde_json::Value {
        let out = tempfile::tempdir().unwrap();
        let o = psonn()
            .args([
                "train",
                "--backend",
                "cpu",
                "--iterations",
                "20",
                "--json",
                "--out",
            ])
            .arg(out.path())
            .args(args)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let from_file = summary(&[
        "--data",
        &data,
        "--inputs",
        "theta2_ref,l2_ref",
        "--outputs",
        "theta2,l2",
        "--range",
        "theta2_ref=-18:18",
        "--range",
        "theta2=-18:18",
        "--range",
        "l2_ref=69:154",
        "--range",
        "l2=69:154",
    ]);
    let builtin = summary(&[]);
    let (a, b) = (
        from_file["final_e_t"].as_f64().unwrap(),
        builtin["final_e_t"].as_f64().unwrap(),
    );
    // The CSV holds decimal text of the same numbers; the fit agrees to a few ULP of the data.
    assert!((a - b).abs() < 1e-4 * b, "file {a} vs built-in {b}");
}

#[test]
fn simulate_refuses_bad_waypoints() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("w.csv");
    std::fs::write(&file, "t,theta2,l2\n0,0,100\n1,30,100\n").unwrap();
    refused(
        psonn()
            .args(["simulate", "hydraulic", "--trajectory"])
            .arg(&file)
            .arg("--out")
            .arg(dir.path()),
        "w.csv:3: theta2 = 30° is outside ±18°",
    );
    refused(
        psonn()
            .args(["simulate", "hydraulic", "--noise-l-mm", "-1", "--out"])
            .arg(dir.path()),
        "--noise-l-mm",
    );
}

#[test]
fn reproduce_writes_report_summary_and_figures() {
    let dir = tempfile::tempdir().unwrap();
    let output = psonn()
        .args([
            "reproduce",
            "--backend",
            "cpu",
            "--seeds",
            "2",
            "--iterations",
            "60",
            "--json",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let s: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(s.as_array().unwrap().len(), 2);
    assert_eq!(s[0]["experiment"], "arbitrary");
    assert_eq!(s[1]["samples"], 240);
    assert_eq!(s[0]["crossing"].as_array().unwrap().len(), 2);
    assert_eq!(s[0]["crossing_lm"].as_array().unwrap().len(), 2);
    for method in ["pso", "bp", "lm"] {
        assert!(
            s[1][method]["e_t"]["mean"].as_f64().unwrap() > 0.0,
            "{method}"
        );
        assert!(s[1][method]["wall_time_s"]["mean"].as_f64().unwrap() > 0.0);
    }
    for e in 0..2 {
        let c = &s[e]["control"];
        let (without, with) = (
            c["model_error_without"].as_f64().unwrap(),
            c["model_error_with"].as_f64().unwrap(),
        );
        assert!(
            with < without,
            "the correction should lower the model's error: {with} vs {without}"
        );
        assert!(c["theta_rms_deg_with"].as_f64().unwrap() > 0.0);
    }
    let report = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(report.contains("Table 2") && report.contains("0.010995") && report.contains("388"));
    assert!(report.contains("LM-NN (psonn)") && report.contains("| 96.425 | 93.0746 |"));
    assert!(!report.contains("n/a"), "every paper value is quoted");
    assert!(report.contains("## Control"));
    for e in ["arbitrary", "circle"] {
        for fig in ["fig7", "fig8", "fig9"] {
            let svg = std::fs::read_to_string(dir.path().join(format!("{fig}-{e}.svg"))).unwrap();
            assert!(
                svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
                "{fig}-{e}.svg"
            );
            assert!(
                svg.contains("PSO-NN") && svg.contains("BP-NN"),
                "{fig}-{e}.svg lacks a series"
            );
            let png = std::fs::read(dir.path().join(format!("{fig}-{e}.png"))).unwrap();
            assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{fig}-{e}.png");
            let img = image::load_from_memory(&png).unwrap();
            assert_eq!((img.width(), img.height()), (900, 500));
        }
    }
}

/// `psonn reproduce --swarm SWARM` on one seed of `iterations`: its JSON summary, and report.md
/// followed by Figure 9 (circle) as SVG text.
fn reproduce_with(swarm: &str, iterations: &str) -> (serde_json::Value, String) {
    let dir = tempfile::tempdir().unwrap();
    let output = psonn()
        .args([
            "reproduce",
            "--backend",
            "cpu",
            "--seeds",
            "1",
            "--iterations",
            iterations,
            "--swarm",
            swarm,
            "--json",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let report = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    let fig9 = std::fs::read_to_string(dir.path().join("fig9-circle.svg")).unwrap();
    (
        serde_json::from_slice(&output.stdout).unwrap(),
        format!("{report}\n{fig9}"),
    )
}

#[test]
fn reproduce_runs_the_best_swarm_beside_the_papers_and_labels_it() {
    let (s, report) = reproduce_with("best", "30");
    for e in 0..2 {
        let v = &s[e]["variant"];
        assert_eq!(v["label"], "PSO-NN, constriction, 450 particles", "{v}");
        assert!(v["summary"]["e_t"]["mean"].as_f64().unwrap() > 0.0);
        assert_ne!(
            v["summary"]["e_t"], s[e]["pso"]["e_t"],
            "another swarm than the paper's"
        );
    }
    assert!(report.contains("## Beside the paper's swarm: PSO-NN, constriction, 450 particles"));
    assert!(report.contains("Not the paper's method"));
    let fig9 = report.split("<svg").nth(1).unwrap_or_default();
    assert!(
        fig9.contains("constriction, 450 particles"),
        "the variant's curve in Figure 9"
    );
}

#[test]
fn reproduce_runs_the_hybrid_beside_the_papers_and_labels_it_pso_lm() {
    let (s, report) = reproduce_with("hybrid", "40");
    for e in 0..2 {
        let v = &s[e]["variant"];
        assert!(
            v["label"]
                .as_str()
                .unwrap()
                .starts_with("PSO-LM-NN, 45 particles"),
            "{v}"
        );
        // The polish's LM epochs take the swarm below where 40 PSO iterations leave it.
        assert!(
            v["summary"]["e_t"]["mean"].as_f64().unwrap()
                < s[e]["pso"]["e_t"]["mean"].as_f64().unwrap(),
            "{v}"
        );
    }
    assert!(report.contains("## Beside the paper's swarm: PSO-LM-NN"));
    assert!(report.contains("Levenberg–Marquardt polishes"));
}

#[test]
fn reproduce_refuses_an_unknown_swarm() {
    refused(
        psonn().args(["reproduce", "--swarm", "fastest"]),
        "--swarm: expected paper, best or hybrid, got 'fastest'",
    );
}

#[test]
fn reproduce_refuses_zero_seeds() {
    refused(
        psonn().args(["reproduce", "--seeds", "0"]),
        "--seeds: must be 1 to 1000",
    );
}

#[test]
fn tune_scara_writes_gains_metrics_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let o = psonn()
        .args([
            "tune",
            "scara",
            "--backend",
            "cpu",
            "--joint",
            "2",
            "--coupled",
            "--particles",
            "8",
            "--iterations",
            "10",
            "--json",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s[0]["joint"], 2);
    assert_eq!(s[0]["iterations"], 10);
    assert!(s[0]["pso"]["w"].as_f64().unwrap() > 0.0);
    for f in [
        "convergence-joint2.svg",
        "convergence-joint2.png",
        "step-joint2.svg",
        "step-joint2.png",
    ] {
        assert!(dir.path().join(f).exists(), "{f}");
    }
    refused(
        psonn().args(["tune", "scara", "--joint", "3"]),
        "--joint: expected 1, 2 or both",
    );
}
