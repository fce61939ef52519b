//! NARX identification through the real binary on a known nonlinear difference equation.

mod common;

use common::{json_of, linear_record, psonn};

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

/// `psonn train` of a 4-6-1 NARX net (lags 2,2) on the known system in `dir` (written on first
/// use), first half training.
fn known_command(dir: &std::path::Path) -> assert_cmd::Command {
    let data = dir.join("system.csv");
    if !data.exists() {
        std::fs::write(&data, known_system(300)).unwrap();
    }
    let mut cmd = psonn();
    cmd.args([
        "train",
        "--backend",
        "cpu",
        "--lags",
        "2,2",
        "--layers",
        "4,6,1",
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
    .arg(&data);
    cmd
}

/// [`known_command`] with `args`: the summary.
fn train_known(dir: &std::path::Path, args: &[&str]) -> serde_json::Value {
    let o = known_command(dir)
        .arg("--json")
        .args(args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn a_simulation_fit_is_recorded_and_the_same_on_every_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let run = |threads: &str, out: &str| {
        train_known(
            dir.path(),
            &[
                "--fit",
                "simulation",
                "--horizon",
                "40",
                "--particles",
                "20",
                "--iterations",
                "60",
                "--threads",
                threads,
                "--out",
                &dir.path().join(out).display().to_string(),
            ],
        )
    };
    let (one, two) = (run("1", "a"), run("2", "b"));
    assert_eq!(
        one["final_e_t"], two["final_e_t"],
        "the same bits on 1 and 2 threads"
    );
    assert_eq!(one["config"]["fit"]["mode"], "simulation");
    assert_eq!(one["config"]["fit"]["horizon"], 40);
    let one_step = train_known(
        dir.path(),
        &[
            "--particles",
            "20",
            "--iterations",
            "60",
            "--out",
            &dir.path().join("c").display().to_string(),
        ],
    );
    assert_eq!(one_step["config"]["fit"]["mode"], "one-step");
    assert_ne!(one_step["final_e_t"], one["final_e_t"], "another objective");
}

#[test]
fn a_simulation_fit_resumes_to_the_uninterrupted_result() {
    let dir = tempfile::tempdir().unwrap();
    let out = |name: &str| dir.path().join(name).display().to_string();
    let flags = [
        "--fit",
        "simulation",
        "--particles",
        "12",
        "--iterations",
        "80",
        "--seed",
        "5",
    ];
    let whole = train_known(
        dir.path(),
        &[&flags[..], &["--out", &out("whole")]].concat(),
    );
    let o = known_command(dir.path())
        .arg("--quiet")
        .args(flags)
        .args(["--stop-after", "30", "--out", &out("sliced")])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let resumed = train_known(
        dir.path(),
        &[&flags[..], &["--resume", &out("sliced")]].concat(),
    );
    assert_eq!(resumed["final_e_t"], whole["final_e_t"]);
}

#[test]
fn a_simulation_fit_is_refused_where_it_has_no_meaning() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("system.csv");
    std::fs::write(&data, known_system(100)).unwrap();
    let base = |extra: &[&str]| {
        let mut c = psonn();
        c.args([
            "train",
            "--quiet",
            "--inputs",
            "u",
            "--outputs",
            "y",
            "--data",
        ])
        .arg(&data)
        .args(extra);
        c
    };
    common::refused(
        &mut base(&[
            "--layers",
            "1,4,1",
            "--fit",
            "simulation",
            "--split",
            "halves",
        ]),
        "--fit: --fit simulation needs --lags",
    );
    common::refused(
        &mut base(&[
            "--lags",
            "2,2",
            "--layers",
            "4,4,1",
            "--fit",
            "simulation",
            "--split",
            "halves",
            "--method",
            "bp",
        ]),
        "--fit: --fit simulation is for PSO and LM",
    );
    common::refused(
        &mut base(&[
            "--lags",
            "2,2",
            "--layers",
            "4,4,1",
            "--fit",
            "simulation",
            "--split",
            "interleaved",
        ]),
        "--fit: --fit simulation needs contiguous training rows",
    );
    common::refused(
        &mut base(&["--lags", "2,2", "--layers", "4,4,1", "--horizon", "10"]),
        "--horizon: a horizon is for --fit simulation",
    );
    common::refused(
        &mut base(&[
            "--lags",
            "2,2",
            "--layers",
            "4,4,1",
            "--fit",
            "simulation",
            "--split",
            "halves",
            "--numerics",
            "fast",
        ]),
        "--fit: --numerics fast is not implemented for --fit simulation",
    );
}

/// `psonn train` of a 2-3-1 NARX net with lags 1,1 on the u, y columns of [`linear_record`]
/// files, into `dir/run`, its summary on stdout.
fn train_linear(dir: &std::path::Path) -> assert_cmd::Command {
    let mut cmd = psonn();
    cmd.args(["train", "--backend", "cpu", "--json", "--lags", "1,1"])
        .args(["--layers", "2,3,1", "--inputs", "u", "--outputs", "y"])
        .args(["--out", &dir.join("run").display().to_string()]);
    cmd
}

/// A simulation fit started at the exact ARX model: a spread of 1e-6, one iteration.
const AT_ARX: [&str; 8] = [
    "--fit",
    "simulation",
    "--init-from-arx",
    "--init-range=-0.000001:0.000001",
    "--particles",
    "4",
    "--iterations",
    "1",
];

#[test]
fn a_separate_test_record_is_simulated_from_its_own_first_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let (train, test) = (dir.path().join("train.csv"), dir.path().join("test.csv"));
    std::fs::write(&train, linear_record(200, 0.0, 0.0)).unwrap();
    // Another experiment: it starts far from where the training record ends.
    std::fs::write(&test, linear_record(120, 2.0, 1.3)).unwrap();
    let s = json_of(
        train_linear(dir.path())
            .args(["--iterations", "20", "--data"])
            .arg(&train)
            .arg("--test-data")
            .arg(&test),
    );
    assert_eq!(s["train"]["samples"], 199, "every row of --data trains");
    assert_eq!(s["test"]["samples"], 119, "every row of --test-data tests");
    // ARX is exact for this system: its free run matches only if it starts from the test
    // record's own measured output, not from where the training record ended.
    let arx = s["narx"]["arx"]["free_run"][0]["rms"].as_f64().unwrap();
    assert!(arx < 1e-4, "ARX free-run RMS {arx}");
    // The output-error baseline starts around ARX and refines it on the simulation error.
    let oe = s["narx"]["oe"]["free_run"][0]["rms"].as_f64().unwrap();
    assert!(oe < 1e-3, "OE free-run RMS {oe}");
    for picture in ["free-run-y.svg", "free-run-y.png"] {
        assert!(dir.path().join("run").join(picture).exists(), "{picture}");
    }
    let svg = std::fs::read_to_string(dir.path().join("run/free-run-y.svg")).unwrap();
    assert!(svg.contains("network, free run") && svg.contains("ARX, free run"));
    assert!(svg.contains("OE, free run"));
}

#[test]
fn a_warm_started_simulation_fit_searches_around_the_start_model() {
    let dir = tempfile::tempdir().unwrap();
    let out = |name: &str| dir.path().join(name).display().to_string();
    train_known(
        dir.path(),
        &[
            "--particles",
            "20",
            "--iterations",
            "200",
            "--out",
            &out("start"),
        ],
    );
    let start_model = out("start") + "/model.json";
    let warm = train_known(
        dir.path(),
        &[
            "--fit",
            "simulation",
            "--init-from",
            &start_model,
            "--init-range=-0.001:0.001",
            "--v-max",
            "0.001",
            "--particles",
            "8",
            "--iterations",
            "5",
            "--out",
            &out("warm"),
        ],
    );
    assert_eq!(warm["config"]["fit"]["mode"], "simulation");
    let weights = |path: &str| -> Vec<f64> {
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        m["weights"]
            .as_array()
            .unwrap()
            .iter()
            .map(|w| w.as_f64().unwrap())
            .collect()
    };
    let (a, b) = (
        weights(&start_model),
        weights(&(out("warm") + "/model.json")),
    );
    let moved = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(
        moved <= 0.001 * 6.0 + 1e-6,
        "at most the spread and 5 steps of v_max: {moved}"
    );

    // A model of another network is refused, naming the flag.
    common::refused(
        psonn()
            .args([
                "train", "--quiet", "--lags", "2,2", "--layers", "4,7,1", "--inputs", "u",
            ])
            .args([
                "--outputs",
                "y",
                "--split",
                "halves",
                "--fit",
                "simulation",
                "--data",
            ])
            .arg(dir.path().join("system.csv"))
            .args(["--init-from", &start_model, "--out", &out("other")]),
        "--init-from:",
    );
    common::refused(
        psonn().args(["train", "--quiet", "--init-from", &start_model]),
        "--init-from: a warm start is for --fit simulation",
    );
}

/// Records of y(t) = 0.5 y(t−1) + 0.3 u(t−1) in one file, numbered by an `experiment` column,
/// each with its own start (far from where the one before ended).
fn records_file(records: &[(usize, f64, f64)]) -> String {
    let mut s = String::from("experiment,u,y\n");
    for (k, &(n, y0, phase)) in records.iter().enumerate() {
        for line in linear_record(n, y0, phase).lines().skip(1) {
            s.push_str(&format!("{},{line}\n", k + 1));
        }
    }
    s
}

fn train_records(
    dir: &std::path::Path,
    data: &std::path::Path,
    extra: &[&str],
) -> std::process::Output {
    train_linear(dir)
        .args(["--iterations", "20", "--split", "halves"])
        .args(extra)
        .arg("--data")
        .arg(data)
        .output()
        .unwrap()
}

#[test]
fn records_are_lagged_and_simulated_each_from_its_own_start() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("records.csv");
    std::fs::write(
        &data,
        records_file(&[(100, 0.0, 0.0), (60, 2.0, 1.3), (40, -1.5, 2.1)]),
    )
    .unwrap();
    let o = train_records(dir.path(), &data, &["--record", "experiment"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let samples = s["train"]["samples"].as_u64().unwrap() + s["test"]["samples"].as_u64().unwrap();
    assert_eq!(
        samples,
        99 + 59 + 39,
        "each record loses its own first step to the lag"
    );
    // ARX is exact on every record: its free run is exact only if no regressor reaches across a
    // record boundary and each record starts from its own measured output.
    let arx = s["narx"]["arx"]["free_run"][0]["rms"].as_f64().unwrap();
    assert!(arx < 1e-4, "ARX free-run RMS {arx}");
    // The same file read as one record: the jumps between experiments spoil the fit.
    let whole = train_records(dir.path(), &data, &[]);
    assert!(
        whole.status.success(),
        "{}",
        String::from_utf8_lossy(&whole.stderr)
    );
    let w: serde_json::Value = serde_json::from_slice(&whole.stdout).unwrap();
    let arx_whole = w["narx"]["arx"]["free_run"][0]["rms"].as_f64().unwrap();
    assert!(
        arx_whole > 100.0 * arx.max(1e-9),
        "{arx_whole} against {arx}"
    );
}

#[test]
fn simulation_windows_never_cross_a_record_boundary() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("records.csv");
    // The training half (the file's first 80 rows) holds the boundary, at row 40; both records
    // start at rest, inside the range where the network started at ARX reproduces it.
    std::fs::write(&data, records_file(&[(40, 0.0, 0.0), (120, 0.0, 1.3)])).unwrap();
    // Started at the exact ARX model (a spread of 1e-6, one iteration), the simulation error
    // over the training windows is nearly zero unless a window runs from one experiment into
    // the next, where the model is fed the other record's outputs.
    let e_t = |extra: &[&str]| {
        let at_arx = [&AT_ARX[..], &["--horizon", "10"], extra].concat();
        let o = train_records(dir.path(), &data, &at_arx);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(s["config"]["fit"]["mode"], "simulation");
        s["final_e_t"].as_f64().unwrap()
    };
    let (apart, crossing) = (e_t(&["--record", "experiment"]), e_t(&[]));
    assert!(apart < 1e-4, "{apart}");
    assert!(crossing > 100.0 * apart, "{crossing} against {apart}");
}

#[test]
fn records_must_be_contiguous_and_need_lags() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("records.csv");
    let mut text = records_file(&[(30, 0.0, 0.0), (30, 2.0, 1.3)]);
    text.push_str("1,0.5,0.5\n");
    std::fs::write(&data, text).unwrap();
    let o = train_records(dir.path(), &data, &["--record", "experiment"]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains(":62:") && e.contains("record 1 comes back"),
        "{e}"
    );
    let o = psonn()
        .args([
            "train",
            "--backend",
            "cpu",
            "--inputs",
            "u",
            "--outputs",
            "y",
            "--layers",
            "1,3,1",
        ])
        .args(["--record", "experiment", "--data"])
        .arg(&data)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--record"));
}

#[test]
fn an_arx_warm_start_begins_at_the_arx_model() {
    let dir = tempfile::tempdir().unwrap();
    let (train, test) = (dir.path().join("train.csv"), dir.path().join("test.csv"));
    std::fs::write(&train, linear_record(200, 0.0, 0.0)).unwrap();
    std::fs::write(&test, linear_record(120, 2.0, 1.3)).unwrap();
    let run = |extra: &[&str]| {
        train_linear(dir.path())
            .arg("--data")
            .arg(&train)
            .arg("--test-data")
            .arg(&test)
            .args(extra)
            .output()
            .unwrap()
    };
    // One iteration from a spread of 1e-6: the network is ARX, up to the sigmoid's curvature
    // (measured 1.1e-3 free run and 6.3e-4 one step here, against an output of amplitude ~0.6).
    let o = run(&AT_ARX);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rms = |model: &str, part: &str| s["narx"][model][part][0]["rms"].as_f64().unwrap();
    assert!(rms("arx", "free_run") < 1e-4);
    assert!(
        rms("network", "free_run") < 3e-3,
        "{}",
        rms("network", "free_run")
    );
    assert!(
        rms("network", "one_step") < 3e-3,
        "{}",
        rms("network", "one_step")
    );
    for (flags, why) in [
        (
            &["--init-from-arx"][..],
            "a warm start is for --fit simulation",
        ),
        (
            &[
                "--fit",
                "simulation",
                "--init-from-arx",
                "--layers",
                "2,3,3,1",
            ][..],
            "one hidden layer",
        ),
    ] {
        let o = run(flags);
        assert_eq!(o.status.code(), Some(2));
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains("--init-from-arx") && e.contains(why), "{e}");
    }
}

#[test]
fn halves_split_the_record_before_its_parts_are_lagged() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("linear.csv");
    std::fs::write(&data, linear_record(1024, 0.0, 0.0)).unwrap();
    let o = train_linear(dir.path())
        .args(["--lags", "3,3", "--layers", "6,3,1", "--iterations", "5"])
        .args(["--split", "halves", "--data"])
        .arg(&data)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // Rows 0–511 train and 512–1023 test, each part losing its own first three steps to the
    // lags: no test sample is a training target or regressor.
    assert_eq!(s["train"]["samples"], 512 - 3);
    assert_eq!(s["test"]["samples"], 512 - 3);
    // ARX is exact here, and so is its free run of the test half from that half's own start.
    let arx = s["narx"]["arx"]["free_run"][0]["rms"].as_f64().unwrap();
    assert!(arx < 1e-6, "ARX free-run RMS {arx}");
}

#[test]
fn a_dynamic_models_report_leads_with_its_free_run() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("linear.csv");
    std::fs::write(&data, linear_record(200, 0.0, 0.0)).unwrap();
    let mut cmd = psonn();
    let o = cmd
        .args([
            "train",
            "--backend",
            "cpu",
            "--lags",
            "1,1",
            "--layers",
            "2,3,1",
        ])
        .args([
            "--inputs",
            "u",
            "--outputs",
            "y",
            "--iterations",
            "5",
            "--split",
            "halves",
        ])
        .args([
            "--out",
            &dir.path().join("run").display().to_string(),
            "--data",
        ])
        .arg(&data)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    let at = |needle: &str| {
        text.find(needle)
            .unwrap_or_else(|| panic!("no '{needle}' in:\n{text}"))
    };
    assert!(at("network test free-run") < at("test one-step"), "{text}");
    assert!(at("test one-step") < at("CR "), "{text}");
    assert!(text.contains("samples) one-step: E_T"), "{text}");
}

/// LM on the known system with `extra` flags: the summary.
fn lm_narx(dir: &std::path::Path, extra: &[&str]) -> std::process::Output {
    let data = dir.join("system.csv");
    std::fs::write(&data, known_system(400)).unwrap();
    psonn()
        .args([
            "train",
            "--backend",
            "cpu",
            "--json",
            "--method",
            "lm",
            "--lags",
            "2,2",
        ])
        .args([
            "--layers",
            "4,8,1",
            "--iterations",
            "300",
            "--split",
            "halves",
        ])
        .args(["--inputs", "u", "--outputs", "y", "--out"])
        .arg(dir.join("run"))
        .args(extra)
        .arg("--data")
        .arg(&data)
        .output()
        .unwrap()
}

#[test]
fn lm_on_a_time_series_holds_its_latest_samples_out_and_keeps_their_best_epoch() {
    let dir = tempfile::tempdir().unwrap();
    let o = lm_narx(dir.path(), &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["config"]["early_stopping"]["fraction"], 0.15);
    assert_eq!(s["config"]["early_stopping"]["patience"], 6);
    let kept = s["kept_epoch"].as_u64().expect("a kept epoch") as usize;
    // final_e_t is the fitted samples' E_T at the kept epoch, a point of the convergence.
    let curve = common::convergence(&dir.path().join("run"));
    assert!(kept < curve.len());
    assert_eq!(s["final_e_t"].as_f64().unwrap(), curve[kept]);
    // Off: every epoch on every training sample, the last epoch's weights.
    let o = lm_narx(dir.path(), &["--validation-split", "0"]);
    let off: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(off.get("kept_epoch").is_none() && off["config"].get("early_stopping").is_none());
    assert_eq!(
        off["train"]["samples"], s["train"]["samples"],
        "the summary's parts stay"
    );
}

#[test]
fn early_stopping_settings_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    for (flags, message) in [
        (&["--validation-split", "1.5"][..], "--validation-split"),
        (
            &["--validation-split", "0", "--patience", "3"][..],
            "--patience",
        ),
        (&["--patience", "0"][..], "--patience"),
    ] {
        let o = lm_narx(dir.path(), flags);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{flags:?}: {stderr}");
        assert!(stderr.contains(message), "{flags:?}: {stderr}");
    }
    let o = psonn()
        .args(["train", "--quiet", "--validation-split", "0.2", "--out"])
        .arg(dir.path().join("pso"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("early stopping is for --method bp or lm"),
        "{stderr}"
    );
}

#[test]
fn lm_on_the_simulation_error_lowers_it_and_simulates_better_than_one_step_lm() {
    let dir = tempfile::tempdir().unwrap();
    let run = |extra: &[&str]| -> serde_json::Value {
        let o = lm_narx(
            dir.path(),
            &[&["--validation-split", "0", "--iterations", "40"], extra].concat(),
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let one = run(&[]);
    let sim = run(&["--fit", "simulation"]);
    assert_eq!(sim["config"]["fit"]["mode"], "simulation");
    assert_eq!(sim["method"], "lm");
    let free = |s: &serde_json::Value| s["narx"]["network"]["free_run"][0]["rms"].as_f64().unwrap();
    assert!(
        free(&sim) < free(&one),
        "simulation LM {} against one-step LM {}",
        free(&sim),
        free(&one)
    );
    let curve = common::convergence(&dir.path().join("run"));
    // The simulation LM's own curve (its run folder is the last written): every epoch lower.
    assert!(curve.len() > 2);
    assert!(curve.windows(2).all(|w| w[1] < w[0]), "{curve:?}");
}

#[test]
fn a_narx_column_the_data_lack_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let o = psonn()
        .args([
            "train",
            "--quiet",
            "--backend",
            "cpu",
            "--lags",
            "1,1",
            "--layers",
            "2,3,1",
        ])
        .args([
            "--inputs",
            "theta2_cmd",
            "--outputs",
            "theta2",
            "--split",
            "halves",
            "--out",
        ])
        .arg(dir.path().join("run"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("no column 'theta2_cmd'"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn a_linear_path_starts_at_the_arx_model_and_its_fit_is_predicted_as_reported() {
    let dir = tempfile::tempdir().unwrap();
    let (train, test) = (dir.path().join("train.csv"), dir.path().join("test.csv"));
    std::fs::write(&train, common::series_csv(200)).unwrap();
    std::fs::write(&test, common::series_csv(120)).unwrap();
    let run = |extra: &[&str]| {
        train_linear(dir.path())
            .arg("--data")
            .arg(&train)
            .arg("--test-data")
            .arg(&test)
            .args(["--model", "narx-linear"])
            .args(extra)
            .output()
            .unwrap()
    };
    // Every particle within 1e-7 of the start: the ARX model, in f32.
    let o = run(&[
        "--init-range=-0.0000001:0.0000001",
        "--particles",
        "4",
        "--iterations",
        "1",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rms = |model: &str, part: &str| s["narx"][model][part][0]["rms"].as_f64().unwrap();
    for part in ["one_step", "free_run"] {
        let (net, arx) = (rms("network", part), rms("arx", part));
        assert!((net - arx).abs() < 1e-5, "{part}: {net} against ARX {arx}");
    }
    assert_eq!(
        s["params"],
        2 * 3 + 3 + 3 + 1 + 2,
        "the network and the path's 2 coefficients"
    );
    // A fit on the simulation error: lower than where it started, and `predict` replays it.
    let o = run(&[
        "--fit",
        "simulation",
        "--particles",
        "20",
        "--iterations",
        "80",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let curve = common::convergence(&dir.path().join("run"));
    assert!(curve.last() < curve.first(), "{curve:?}");
    let model = dir.path().join("run/model.json");
    let p = common::json_of(
        psonn()
            .args(["predict", "--json", "--model"])
            .arg(&model)
            .arg("--data")
            .arg(&test)
            .args(["--out", &dir.path().join("pred").display().to_string()]),
    );
    assert_eq!(p["free_run"], s["narx"]["network"]["free_run"]);
    for (flags, message) in [
        (
            &["--method", "lm"][..],
            "--method: a linear path beside the network is fitted by a swarm",
        ),
        (
            &["--init-from-arx", "--fit", "simulation"][..],
            "--init-from: a linear path always starts",
        ),
        (
            &["--output-activation", "sigmoid"][..],
            "--output-activation: a linear path adds",
        ),
    ] {
        let o = run(flags);
        assert_eq!(o.status.code(), Some(2), "{flags:?}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(message), "{e}");
    }
}
