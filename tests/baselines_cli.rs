//! The gradient baselines through the real binary: BP-NN with its defaults converges on every
//! shared benchmark record and on the built-in sets, a divergent BP run is stopped and said so,
//! and LM-NN works wherever PSO-NN does (NARX, predict, sweeps).

use std::path::Path;

use tempfile::TempDir;

mod common;

use common::psonn;

fn record(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("data/sysid")
        .join(name)
        .display()
        .to_string()
}

/// The flags that train a 6-10-1 NARX net (lags 3,3) on a record's first half.
fn narx_flags(file: &str, input: &str, output: &str) -> Vec<String> {
    [
        "--data",
        &record(file),
        "--inputs",
        input,
        "--outputs",
        output,
        "--split",
        "halves",
        "--lags",
        "3,3",
        "--layers",
        "6,10,1",
    ]
    .map(String::from)
    .to_vec()
}

/// Trains with `args` on the CPU; the summary, stderr and the E_T history.
fn train(args: &[String]) -> (serde_json::Value, String, Vec<f64>, TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let o = psonn()
        .args(["train", "--backend", "cpu", "--json", "--out"])
        .arg(dir.path())
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{args:?}: {stderr}");
    let summary = serde_json::from_slice(&o.stdout).unwrap();
    let history = std::fs::read_to_string(dir.path().join("convergence.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    (summary, stderr, history, dir)
}

fn with(mut base: Vec<String>, more: &[&str]) -> Vec<String> {
    base.extend(more.iter().map(|s| s.to_string()));
    base
}

#[test]
fn bp_with_its_defaults_converges_on_every_shared_record_and_builtin_set() {
    let cases = [
        (
            "cascaded tanks",
            narx_flags("cascaded_tanks_estimation.csv", "u", "y"),
            "500",
        ),
        (
            "heat exchanger",
            narx_flags("heat_exchanger.csv", "q", "th"),
            "500",
        ),
        (
            "ball and beam",
            narx_flags("ball_and_beam.csv", "u", "y"),
            "500",
        ),
        // 65,536 training rows: a few epochs show the direction.
        ("silverbox", narx_flags("silverbox.csv", "u", "y"), "10"),
        ("arbitrary", vec![], "500"),
        ("circle", vec!["--dataset".into(), "circle".into()], "500"),
    ];
    for (name, flags, epochs) in cases {
        let (s, stderr, history, _) =
            train(&with(flags, &["--method", "bp", "--iterations", epochs]));
        let (first, last) = (history[0], s["final_e_t"].as_f64().unwrap());
        assert!(s.get("halt").is_none(), "{name}: {:?} {stderr}", s["halt"]);
        assert!(
            last.is_finite() && last < 0.8 * first,
            "{name}: E_T {first} → {last}"
        );
        assert!(
            history.windows(2).all(|w| w[1] <= w[0]),
            "{name}: the adaptive step never keeps a worse epoch"
        );
    }
}

#[test]
fn a_fixed_learning_rate_far_too_large_is_stopped_and_reported_as_divergence() {
    let flags = narx_flags("cascaded_tanks_estimation.csv", "u", "y");
    let (s, stderr, history, dir) = train(&with(
        flags,
        &[
            "--method",
            "bp",
            "--bp-step",
            "fixed",
            "--learning-rate",
            "500",
            "--iterations",
            "200",
        ],
    ));
    let halt = &s["halt"];
    assert_eq!(halt["reason"], "diverged", "{s}");
    assert_eq!(halt["suggested_learning_rate"], 50.0);
    let epoch = halt["epoch"].as_u64().unwrap();
    assert!(
        stderr.contains(&format!("BP-NN: diverged at epoch {epoch}"))
            && stderr.contains("--learning-rate 5.000e1"),
        "{stderr}"
    );
    assert_eq!(history.len() as u64, epoch, "epochs before the refused one");
    let best = history.iter().copied().fold(f64::INFINITY, f64::min);
    assert_eq!(
        s["final_e_t"].as_f64().unwrap(),
        best,
        "the best weights are kept"
    );
    assert!(s["train"]["e_t"].as_f64().unwrap().is_finite());
    assert!(dir.path().join("model.json").exists());
}

#[test]
fn lm_trains_a_narx_model_below_bp_from_the_same_start_and_predict_runs_it() {
    let flags = narx_flags("cascaded_tanks_estimation.csv", "u", "y");
    let (lm, _, lm_history, dir) = train(&with(
        flags.clone(),
        // Both on every training sample (LM's default on a time series holds some out).
        &[
            "--method",
            "lm",
            "--iterations",
            "30",
            "--validation-split",
            "0",
        ],
    ));
    let (bp, _, bp_history, _) = train(&with(flags, &["--method", "bp", "--iterations", "30"]));
    assert_eq!(lm["method"], "lm");
    assert_eq!(lm["config"]["lm"]["mu"], 1e-3);
    assert_eq!(
        lm_history[0], bp_history[0],
        "both start from the initial swarm's best"
    );
    let (e_lm, e_bp) = (
        lm["final_e_t"].as_f64().unwrap(),
        bp["final_e_t"].as_f64().unwrap(),
    );
    assert!(e_lm < e_bp, "LM {e_lm} vs BP {e_bp} after 30 epochs");
    assert!(
        lm["narx"]["network"]["one_step"][0]["rms"]
            .as_f64()
            .unwrap()
            > 0.0
    );

    let model = dir.path().join("model.json");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&model).unwrap()).unwrap();
    assert_eq!(m["method"], "lm");
    let pred = tempfile::tempdir().unwrap();
    psonn()
        .args(["predict", "--quiet", "--model"])
        .arg(&model)
        .args(["--data", &record("cascaded_tanks_validation.csv"), "--out"])
        .arg(pred.path())
        .assert()
        .success();
    assert!(pred.path().join("predictions.csv").exists());
}

#[test]
fn a_sweep_runs_lm_in_every_cell() {
    let dir = tempfile::tempdir().unwrap();
    let o = psonn()
        .args([
            "sweep",
            "--backend",
            "cpu",
            "--quiet",
            "--method",
            "lm",
            "--particles",
            "10",
            "--hidden",
            "3,5",
            "--seeds",
            "1",
            "--iterations",
            "20",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("results.json")).unwrap())
            .unwrap();
    let text = results.to_string();
    assert!(text.contains("train_e_t"), "{text}");
    let plan = std::fs::read_to_string(dir.path().join("sweep.json")).unwrap();
    assert!(plan.contains("\"method\": \"lm\""), "{plan}");
}

#[test]
fn lm_refuses_checkpoints_like_bp() {
    common::refused(
        psonn().args([
            "train",
            "--method",
            "lm",
            "--checkpoint-every",
            "10",
            "--iterations",
            "20",
        ]),
        "--checkpoint-every: checkpoints, --resume and --stop-after are for PSO runs",
    );
}
