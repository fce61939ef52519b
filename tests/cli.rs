//! The real `psonn` binary: outputs of `train` and `predict`, and every bad input refused with
//! exit code 2, a one-line message and no summary left behind.

use std::path::Path;

mod common;

use common::{json_of, psonn, refused};

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

fn csv_data(rows: usize) -> String {
    let mut s = String::from("a,b,y\n");
    for i in 0..rows {
        let (a, b) = (
            i as f64 / rows as f64,
            ((i * 7) % rows) as f64 / rows as f64,
        );
        s.push_str(&format!("{a},{b},{}\n", 0.3 * a + 0.6 * b));
    }
    s
}

/// Runs `psonn train` with `args` into a fresh folder and expects exit 2 and `message` on
/// stderr, and no summary.json.
fn refuses(args: &[&str], message: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let output = psonn()
        .args([
            "train",
            "--backend",
            "cpu",
            "--quiet",
            "--iterations",
            "5",
            "--out",
        ])
        .arg(&out)
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{args:?}: stderr {stderr}");
    assert!(
        stderr.contains(message),
        "{args:?}: expected '{message}' in: {stderr}"
    );
    assert_eq!(
        stderr.trim().lines().count(),
        1,
        "{args:?}: not one line: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!out.join("summary.json").exists());
}

#[test]
fn train_on_builtin_data_writes_a_complete_run_folder() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let output = psonn()
        .args([
            "train",
            "--backend",
            "cpu",
            "--iterations",
            "30",
            "--json",
            "--seed",
            "5",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(summary["iterations"], 30);
    assert_eq!(summary["seed"], 5);
    assert_eq!(summary["backend"]["kind"], "cpu");
    assert_eq!(summary["train"]["samples"], 60);
    assert_eq!(summary["test"]["samples"], 60);
    assert_eq!(summary["evaluations"], 45 * 31);
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(written, summary);
    let convergence = std::fs::read_to_string(out.join("convergence.csv")).unwrap();
    assert_eq!(
        convergence.lines().count(),
        32,
        "header + iterations 0..=30"
    );
    let model: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("model.json")).unwrap()).unwrap();
    assert_eq!(model["weights"].as_array().unwrap().len(), 102);
}

#[test]
fn the_same_seed_reproduces_the_summary_numbers() {
    let run = |threads: &str| {
        let dir = tempfile::tempdir().unwrap();
        let output = psonn()
            .args([
                "train",
                "--backend",
                "cpu",
                "--iterations",
                "40",
                "--json",
                "--threads",
                threads,
                "--out",
            ])
            .arg(dir.path())
            .output()
            .unwrap();
        let s: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
        (s["final_e_t"].clone(), s["test"].clone())
    };
    assert_eq!(run("1"), run("2"));
}

#[test]
fn bp_training_starts_where_pso_starts() {
    let dir = tempfile::tempdir().unwrap();
    let first_error = |method: &str| {
        let out = dir.path().join(method);
        psonn()
            .args([
                "train",
                "--backend",
                "cpu",
                "--quiet",
                "--iterations",
                "20",
                "--method",
                method,
                "--out",
            ])
            .arg(&out)
            .assert()
            .success();
        let c = std::fs::read_to_string(out.join("convergence.csv")).unwrap();
        c.lines()
            .nth(1)
            .unwrap()
            .split(',')
            .nth(1)
            .unwrap()
            .parse::<f64>()
            .unwrap()
    };
    let (pso, bp) = (first_error("pso"), first_error("bp"));
    assert!(
        (pso - bp).abs() < 1e-5 * pso,
        "PSO starts at {pso}, BP at {bp}"
    );
}

#[test]
fn train_and_predict_on_a_csv_file() {
    let dir = tempfile::tempdir().unwrap();
    let data = write(dir.path(), "d.csv", &csv_data(40));
    let run = dir.path().join("run");
    psonn()
        .args([
            "train",
            "--backend",
            "cpu",
            "--quiet",
            "--layers",
            "2,5,1",
            "--iterations",
            "50",
        ])
        .args([
            "--data",
            &data,
            "--inputs",
            "a,b",
            "--outputs",
            "y",
            "--range",
            "y=0:1",
            "--out",
        ])
        .arg(&run)
        .assert()
        .success();
    let pred = dir.path().join("pred");
    let model = run.join("model.json").display().to_string();
    let output = psonn()
        .args([
            "predict", "--model", &model, "--data", &data, "--json", "--out",
        ])
        .arg(&pred)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let text = std::fs::read_to_string(pred.join("predictions.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("a,b,y_pred"));
    assert_eq!(lines.count(), 40);
}

#[test]
fn a_prediction_on_inputs_outside_the_fitted_ranges_names_them() {
    let dir = tempfile::tempdir().unwrap();
    let data = write(dir.path(), "d.csv", &csv_data(40));
    let run = dir.path().join("run");
    psonn()
        .args(["train", "--backend", "cpu", "--quiet", "--layers", "2,5,1"])
        .args(["--iterations", "20", "--data", &data, "--inputs", "a,b"])
        .args(["--outputs", "y", "--out"])
        .arg(&run)
        .assert()
        .success();
    let model = run.join("model.json").display().to_string();
    let predict = |data: &str, name: &str| {
        let output = psonn()
            .args(["predict", "--model", &model, "--data", data, "--out"])
            .arg(dir.path().join(name))
            .output()
            .unwrap();
        assert!(output.status.success());
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join(name).join("summary.json")).unwrap(),
        )
        .unwrap();
        (String::from_utf8_lossy(&output.stdout).to_string(), summary)
    };
    // The even rows trained: a and b within 0 … 0.95.
    let inside = write(dir.path(), "inside.csv", "a,b,y\n0.1,0.2,0.3\n0.95,0,0.5\n");
    let (said, summary) = predict(&inside, "inside");
    assert_eq!(summary["outside_range"], serde_json::json!([]));
    assert!(!said.contains("extrapolates"), "{said}");
    // Twice the rows: a and b reach 79/80, past the fitted 0.95, in three rows each.
    let wider = write(dir.path(), "wider.csv", &csv_data(80));
    let (said, summary) = predict(&wider, "wider");
    let outside = summary["outside_range"].as_array().unwrap();
    let columns: Vec<&str> = outside
        .iter()
        .map(|o| o["column"].as_str().unwrap())
        .collect();
    assert_eq!(columns, ["a", "b"]);
    assert!(outside.iter().all(|o| o["rows"] == 3 && o["of"] == 80));
    assert_eq!(outside[0]["fitted"]["max"], 0.95);
    assert!(
        said.contains("the data leave the range the model was fitted on (it extrapolates there): a in 3 of 80 rows (0 … 0.9875 against 0 … 0.95)"),
        "{said}"
    );
}

#[test]
fn fast_numerics_are_recorded_and_the_model_predicts_with_them() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    psonn()
        .args(["train", "--backend", "cpu", "--quiet", "--numerics", "fast"])
        .args(["--iterations", "100", "--out"])
        .arg(&run)
        .assert()
        .success();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["config"]["numerics"], "fast");
    let text = std::fs::read_to_string(run.join("model.json")).unwrap();
    let model: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(model["numerics"], "fast");
    // The same weights predicted with the exact numerics give other bits (same values to
    // rounding): the model file decides, so predictions repeat training's arithmetic.
    let data = write(dir.path(), "d.csv", &csv_data(40));
    let mut outputs = Vec::new();
    for numerics in ["fast", "exact"] {
        let mut m = model.clone();
        m["numerics"] = numerics.into();
        m["inputs"][0]["name"] = "a".into();
        m["inputs"][1]["name"] = "b".into();
        let path = write(dir.path(), &format!("{numerics}.json"), &m.to_string());
        let out = dir.path().join(numerics);
        psonn()
            .args([
                "predict", "--model", &path, "--data", &data, "--quiet", "--out",
            ])
            .arg(&out)
            .assert()
            .success();
        outputs.push(std::fs::read_to_string(out.join("predictions.csv")).unwrap());
    }
    assert_ne!(outputs[0], outputs[1]);
}

#[test]
fn predict_refuses_a_model_whose_inputs_the_data_lack() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    psonn()
        .args([
            "train",
            "--backend",
            "cpu",
            "--quiet",
            "--iterations",
            "3",
            "--out",
        ])
        .arg(&run)
        .assert()
        .success();
    let data = write(dir.path(), "other.csv", &csv_data(5));
    let model = run.join("model.json").display().to_string();
    refused(
        psonn()
            .args(["predict", "--model", &model, "--data", &data, "--out"])
            .arg(dir.path()),
        "no column 'theta2_ref'",
    );
}

#[test]
fn predict_refuses_a_file_that_is_not_a_model() {
    let dir = tempfile::tempdir().unwrap();
    let model = write(dir.path(), "model.json", "{\"format\": \"something-else\"}");
    let data = write(dir.path(), "d.csv", &csv_data(5));
    refused(
        psonn()
            .args(["predict", "--model", &model, "--data", &data, "--out"])
            .arg(dir.path()),
        "not a psonn model",
    );
}

#[test]
fn bad_files_are_refused_naming_file_and_place() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cols = ["--inputs", "a,b", "--outputs", "y", "--layers", "2,3,1"];
    let cases: Vec<(String, &str)> = vec![
        (
            d.join("missing.csv").display().to_string(),
            "missing.csv: No such file",
        ),
        (write(d, "empty.csv", ""), "empty file"),
        (
            write(d, "noheader.csv", "1,2,3\n4,5,6\n"),
            "no column 'a' in the header",
        ),
        (
            write(d, "text.csv", "a,b,y\n1,2,3\n4,x,6\n"),
            "text.csv:3:2: column 'b': 'x' is not a number",
        ),
        (
            write(d, "nan.csv", "a,b,y\n1,2,3\n4,NaN,6\n"),
            "text.csv:3:2".replace("text", "nan").leak(),
        ),
        (
            write(d, "inf.csv", "a,b,y\n1,2,inf\n4,5,6\n"),
            "not a finite number",
        ),
        (
            write(d, "ragged.csv", "a,b,y\n1,2,3\n4,5\n"),
            "ragged.csv:3: ragged row",
        ),
        (
            write(d, "one.csv", "a,b,y\n1,2,3\n"),
            "1 data rows; at least 2",
        ),
    ];
    for (file, message) in cases {
        let mut args = vec!["--data", &file];
        args.extend(cols);
        refuses(&args, message);
    }
}

#[test]
fn unparsable_numbers_are_refused_by_the_parser_with_exit_2() {
    refused(psonn().args(["train", "--iterations", "-3"]), "'-3'");
    refused(
        psonn().args(["train", "--particles", "many"]),
        "--particles",
    );
}

#[test]
fn bad_flags_are_refused_naming_the_flag() {
    refuses(&["--layers", "3,20,2"], "--layers: 3,20,2 has 3 inputs");
    refuses(&["--layers", "2"], "--layers: needs 2 to 16 layers");
    refuses(&["--layers", ""], "--layers");
    refuses(&["--layers", "2,0,2"], "layer sizes must be 1 to 4096");
    refuses(
        &["--numerics", "quick"],
        "--numerics: expected exact or fast",
    );
    refuses(&["--particles", "0"], "--particles: must be 1 to");
    refuses(
        &["--particles", "1000000000000"],
        "--particles: must be 1 to",
    );
    refuses(&["--particles", "40000000"], "bytes of swarm state");
    refuses(&["--iterations", "0"], "--iterations: must be 1 to");
    refuses(
        &["--range", "theta2=5:5"],
        "--range: theta2: needs finite min < max",
    );
    refuses(&["--range", "theta2=9:1"], "needs finite min < max");
    refuses(
        &["--range", "nosuch=0:1"],
        "'nosuch' is neither an input nor an output",
    );
    refuses(&["--c1", "9"], "--c1: c1 must be in [0, 4]");
    refuses(&["--c2", "NaN"], "--c2");
    refuses(
        &["--inertia", "2:0.4"],
        "--inertia: the start weight must be in [0, 1.2]",
    );
    refuses(&["--v-max", "0"], "--v-max: must be in (0, 1e6]");
    refuses(&["--gain", "-1"], "--gain");
    refuses(
        &["--method", "ga"],
        "--method: expected one of pso, bp, lm, pso-lm, clpso",
    );
    refuses(
        &["--backend", "tpu"],
        "--backend: expected auto, cpu or gpu",
    );
    refuses(
        &["--gpu-kernel", "warp"],
        "--gpu-kernel: expected auto, workgroup, thread, split or wide, got 'warp'",
    );
    refuses(
        &["--split", "random"],
        "--split: expected interleaved, halves or column",
    );
    refuses(&["--split", "column"], "needs a column named 'split'");
    refuses(
        &["--method", "bp", "--learning-rate", "5000"],
        "--learning-rate: must be in (0, 1000]",
    );
    refuses(
        &["--method", "bp", "--bp-step", "bold"],
        "--bp-step: expected adaptive or fixed, got 'bold'",
    );
    refuses(
        &["--method", "lm", "--mu", "0"],
        "--mu: must be a finite number > 0",
    );
    refuses(
        &["--method", "lm", "--mu", "1", "--mu-max", "0.5"],
        "--mu-max: must be finite and at least --mu",
    );
    refuses(
        &["--method", "lm", "--min-gradient", "-1"],
        "--min-gradient",
    );
    refuses(
        &["--method", "lm", "--layers", "2,100,100,2"],
        "--method: LM takes models of up to 4096 parameters",
    );
    refuses(
        &["--method", "bp", "--momentum", "1"],
        "--momentum: must be in [0, 1)",
    );
    refuses(
        &["--topology", "ring", "--ring-radius", "30"],
        "--ring-radius",
    );
    refuses(&["--target-error", "-1"], "--target-error");
    refuses(
        &["--walls", "periodic"],
        "--walls: walls are the bounds' (without --bounds a particle meets none)",
    );
    refuses(
        &["--walls", "bounce", "--bounds=-1:1"],
        "--walls: expected absorb, clamp or periodic, got 'bounce'",
    );
    refuses(
        &["--init-velocity", "0.5:-0.5"],
        "--init-velocity: needs finite LO ≤ HI, got 0.5:-0.5",
    );
    refuses(
        &["--topology", "nearest:3:3"],
        "--topology: the nearest neighbours' distance is p = 1 (Manhattan) or 2 (Euclidean), got 3",
    );
    refuses(
        &["--data", "x.csv"],
        "--data: a CSV file needs --inputs and --outputs",
    );
}

#[test]
fn auto_backend_runs_everywhere_and_says_what_it_used() {
    let dir = tempfile::tempdir().unwrap();
    let output = psonn()
        .args(["train", "--iterations", "5", "--json", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let s: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let kind = s["backend"]["kind"].as_str().unwrap().to_string();
    assert!(kind == "cpu" || kind == "gpu", "auto chose {kind}");
    if kind == "cpu" {
        assert!(String::from_utf8_lossy(&output.stderr).contains("notice: using the CPU backend"));
    }
}

#[test]
fn a_gpu_run_records_its_adapter_and_kernel_shape() {
    let Some(agreement) = common::skips::gpu_adapter("GPU run summary") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let s = json_of(
        psonn()
            .args(["train", "--backend", "gpu", "--gpu-kernel", "split"])
            .args(["--iterations", "5", "--json", "--out"])
            .arg(dir.path()),
    );
    let b = &s["backend"];
    assert!(b["name"].as_str().is_some_and(|n| !n.is_empty()), "{b}");
    assert!(b["driver"].as_str().is_some(), "{b}");
    assert!(b["graphics_backend"].as_str().is_some(), "{b}");
    assert_eq!(s["gpu_kernel"], "split");
    assert_eq!(b["agreement"], serde_json::json!(agreement), "{b}");
}

#[test]
fn bench_honours_budgets_and_reports_break_even() {
    let dir = tempfile::tempdir().unwrap();
    let o = psonn()
        .args([
            "bench",
            "--backend",
            "cpu",
            "--particles",
            "10,40",
            "--samples",
            "30",
            "--hidden",
            "3,6",
            "--budget-evaluations",
            "400",
            "--json",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let iterations: Vec<u64> = s["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["iterations"].as_u64().unwrap())
        .collect();
    assert_eq!(
        iterations,
        vec![40, 10, 40, 10],
        "400 evaluations = 40 × 10 = 10 × 40"
    );
    assert_eq!(s["budget"]["kind"], "evaluations");
    assert!(
        s["break_even"].as_array().unwrap().is_empty(),
        "no GPU row, no break-even"
    );
    refused(
        psonn().args(["bench", "--budget-seconds", "0"]),
        "--budget-seconds",
    );
}

#[test]
fn bench_measures_the_simulation_error_in_particle_steps() {
    let dir = tempfile::tempdir().unwrap();
    let s = json_of(
        psonn()
            .args([
                "bench",
                "--backend",
                "cpu",
                "--fit",
                "simulation",
                "--lags",
                "2,2",
            ])
            .args(["--particles", "20", "--samples", "50", "--iterations", "2"])
            .args(["--json", "--out"])
            .arg(dir.path()),
    );
    let row = &s["rows"][0];
    assert_eq!(row["fit"], "simulation");
    assert_eq!(
        row["layers"],
        serde_json::json!([4, 10, 1]),
        "NU+NY,10,1 by default"
    );
    let rate = row["forward_passes_per_s"].as_f64().unwrap();
    let per_iteration = row["seconds_per_iteration"].as_f64().unwrap();
    assert!(
        (rate * per_iteration / (20.0 * 50.0) - 1.0).abs() < 1e-6,
        "{row}"
    );
    refused(
        psonn().args(["bench", "--fit", "simulation", "--layers", "2,20,2"]),
        "--layers",
    );
    refused(psonn().args(["bench", "--fit", "free-run"]), "--fit");
}

#[test]
fn a_reader_that_closes_the_pipe_early_ends_the_run_quietly() {
    let dir = tempfile::tempdir().unwrap();
    let bin = assert_cmd::cargo::cargo_bin("psonn");
    let mut child = std::process::Command::new(bin)
        .args(["train", "--backend", "cpu", "--iterations", "20", "--json"])
        .arg("--out")
        .arg(dir.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // `| head -c 0`: the reader is gone before psonn writes its summary.
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        matches!(o.status.code(), Some(0)),
        "{:?}: {stderr}",
        o.status
    );
    assert!(
        !stderr.contains("panicked") && !stderr.contains("Broken pipe"),
        "{stderr}"
    );
    assert!(
        dir.path().join("summary.json").exists(),
        "the results are on disk"
    );
}

#[test]
fn a_bench_case_one_backend_refuses_keeps_the_other_rows_and_says_why() {
    let Some(_) = common::skips::gpu_adapter("bench with a refused GPU case") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // 1,000 steps of a 6-10-1 simulation: past a CPU driver's shader-loop cap, within a GPU's.
    let o = psonn()
        .args([
            "bench",
            "--fit",
            "simulation",
            "--particles",
            "100",
            "--samples",
            "1000",
        ])
        .args(["--iterations", "2", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("bench.json")).unwrap())
            .unwrap();
    let rows = report["rows"].as_array().unwrap();
    assert_eq!(rows[0]["backend"], "cpu", "{report}");
    let refused = report["refused"].as_array().unwrap();
    match rows.get(1) {
        Some(gpu) => assert_eq!(gpu["kernel"], "narx-sim", "the simulation kernel: {gpu}"),
        None => {
            assert_eq!(refused.len(), 1, "{report}");
            assert_eq!(refused[0]["backend"], "software-gpu");
            let reason = refused[0]["reason"].as_str().unwrap();
            assert!(reason.contains("loop"), "{reason}");
            assert!(String::from_utf8_lossy(&o.stderr).contains("refused"));
        }
    }
}

#[test]
fn a_gpu_bench_alone_says_it_has_no_cpu_figure_to_compare_with() {
    let Some(_) = common::skips::gpu_adapter("bench on the GPU alone") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let o = psonn()
        .args([
            "bench",
            "--backend",
            "gpu",
            "--particles",
            "45",
            "--samples",
            "60",
        ])
        .args(["--iterations", "3", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("no CPU figure"), "{stdout}");
    assert!(!stdout.contains("faster at no measured size"), "{stdout}");
    assert!(
        stdout.contains("(Vulkan)") || stdout.contains("(Gl)"),
        "the graphics API: {stdout}"
    );
}

#[test]
fn a_fast_run_on_a_gpu_promises_bounded_agreement_only() {
    let Some(_) = common::skips::gpu_adapter("agreement of a fast run") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let s = json_of(
        psonn()
            .args([
                "train",
                "--backend",
                "gpu",
                "--numerics",
                "fast",
                "--iterations",
                "5",
            ])
            .args(["--json", "--out"])
            .arg(dir.path()),
    );
    assert_eq!(s["backend"]["agreement"], "bounded", "{}", s["backend"]);
}

#[test]
fn results_csv_lists_hidden_sizes_by_number() {
    let dir = tempfile::tempdir().unwrap();
    let o = psonn()
        .args(["sweep", "--backend", "cpu", "--quiet", "--particles", "6"])
        .args([
            "--hidden",
            "10,5",
            "--seeds",
            "1",
            "--iterations",
            "3",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(dir.path().join("results.csv")).unwrap();
    let hidden: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap())
        .collect();
    assert_eq!(hidden, vec!["5", "10"], "{csv}");
}

/// The weights of `model.json` in `dir`.
fn model_weights(dir: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("model.json")).unwrap();
    serde_json::from_str::<serde_json::Value>(&text).unwrap()["weights"].clone()
}

#[test]
fn every_forced_vector_unit_trains_to_the_same_bits_and_the_summary_says_which_ran() {
    let dir = tempfile::tempdir().unwrap();
    let run = |level: Option<&str>, extra: &[&str]| {
        let out = dir
            .path()
            .join(format!("{}-{}", level.unwrap_or("widest"), extra.len()));
        let mut cmd = psonn();
        cmd.args([
            "train",
            "--backend",
            "cpu",
            "--iterations",
            "60",
            "--particles",
            "20",
        ])
        .args(extra)
        .args(["--json", "--out"])
        .arg(&out);
        if let Some(level) = level {
            cmd.env("PSONN_CPU_LEVEL", level);
        }
        let summary = json_of(&mut cmd);
        (model_weights(&out), summary["backend"]["name"].clone())
    };
    // The paper's net (the one-hidden-layer path and the update), and a NARX simulation fit
    // (the simulation lanes).
    let csv = dir.path().join("series.csv");
    std::fs::write(&csv, common::series_csv(120)).unwrap();
    let narx = [
        "--data",
        csv.to_str().unwrap(),
        "--inputs",
        "u",
        "--outputs",
        "y",
        "--lags",
        "2,2",
        "--layers",
        "4,6,1",
        "--fit",
        "simulation",
        "--split",
        "halves",
    ];
    for extra in [&[][..], &narx[..]] {
        let (widest, _) = run(None, extra);
        for level in ["scalar", "avx2", "avx512"] {
            let (weights, name) = run(Some(level), extra);
            assert_eq!(weights, widest, "{level} {extra:?}");
            if level == "scalar" {
                assert!(name.as_str().unwrap().contains("scalar"), "{name}");
            }
        }
    }
    refused(
        psonn()
            .args(["train", "--backend", "cpu", "--iterations", "2"])
            .env("PSONN_CPU_LEVEL", "sse9"),
        "PSONN_CPU_LEVEL: expected scalar, avx2 or avx512, got 'sse9'",
    );
}

#[test]
fn a_csv_training_without_layers_sizes_the_network_from_its_columns_and_says_it_is_static() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("rec.csv");
    std::fs::write(&data, common::linear_record(60, 0.0, 0.0)).unwrap();
    let o = common::psonn()
        .args(["train", "--backend", "cpu", "--json", "--iterations", "5"])
        .args(["--inputs", "u", "--outputs", "y", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(dir.path().join("run"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["layers"], serde_json::json!([1, 20, 1]));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("without --lags the rows are fitted as independent samples"),
        "{stderr}"
    );
    // With lags the first layer is the regressors.
    let s = common::json_of(
        common::psonn()
            .args([
                "train",
                "--backend",
                "cpu",
                "--json",
                "--iterations",
                "5",
                "--lags",
                "2,3",
            ])
            .args([
                "--inputs",
                "u",
                "--outputs",
                "y",
                "--split",
                "halves",
                "--data",
            ])
            .arg(&data)
            .arg("--out")
            .arg(dir.path().join("narx")),
    );
    assert_eq!(s["layers"], serde_json::json!([5, 20, 1]));
}
