//! Neural state-space models (`psonn train --model ss`) through the real binary: the start at
//! the ARX realisation, the fit, `predict`, determinism, resume, and the settings it refuses.

mod common;

use common::{json_of, linear_record, psonn, refused, series_csv};

/// `psonn train --model ss` on the u, y columns of `train` (and `test`, when given), into
/// `dir/<out>`, its summary on stdout.
fn train_ss(
    dir: &std::path::Path,
    (train, test): (&std::path::Path, Option<&std::path::Path>),
    out: &str,
    args: &[&str],
) -> assert_cmd::Command {
    let mut cmd = psonn();
    cmd.args(["train", "--backend", "cpu", "--json", "--model", "ss"])
        .args(["--inputs", "u", "--outputs", "y", "--data"])
        .arg(train)
        .args(["--out", &dir.join(out).display().to_string()])
        .args(args);
    if let Some(test) = test {
        cmd.arg("--test-data").arg(test);
    }
    cmd
}

fn rms(summary: &serde_json::Value, model: &str, part: &str) -> f64 {
    summary["narx"][model][part][0]["rms"].as_f64().unwrap()
}

/// The free-run RMS `psonn predict` gives `model` on the record `test`.
fn predicted_free_run_rms(
    dir: &std::path::Path,
    model: &std::path::Path,
    test: &std::path::Path,
) -> f64 {
    let p = json_of(
        psonn()
            .args(["predict", "--json", "--model"])
            .arg(model)
            .arg("--data")
            .arg(test)
            .args(["--out", &dir.join("pred").display().to_string()]),
    );
    p["free_run"][0]["rms"].as_f64().unwrap()
}

#[test]
fn a_state_space_model_at_its_start_simulates_as_the_arx_model() {
    let dir = tempfile::tempdir().unwrap();
    let (train, test) = (dir.path().join("train.csv"), dir.path().join("test.csv"));
    std::fs::write(&train, linear_record(200, 0.0, 0.0)).unwrap();
    std::fs::write(&test, linear_record(120, 2.0, 1.3)).unwrap();
    // Every particle within 1e-7 of the realisation, one iteration.
    let s = json_of(&mut train_ss(
        dir.path(),
        (&train, Some(&test)),
        "run",
        &[
            "--lags",
            "2,2",
            "--init-range=-0.0000001:0.0000001",
            "--particles",
            "4",
            "--iterations",
            "1",
        ],
    ));
    assert_eq!(s["state_space"]["states"], 2, "outputs × lags by default");
    for part in ["free_run", "one_step"] {
        let (ss, arx) = (rms(&s, "network", part), rms(&s, "arx", part));
        assert!((ss - arx).abs() < 1e-5, "{part}: {ss} against ARX {arx}");
    }
}

#[test]
fn a_state_space_swarm_without_settings_gets_the_documented_ones_and_flags_override_them() {
    let dir = tempfile::tempdir().unwrap();
    let train = dir.path().join("train.csv");
    std::fs::write(&train, linear_record(200, 0.0, 0.0)).unwrap();
    let pso = |args: &[&str], out: &str| {
        let s = json_of(&mut train_ss(dir.path(), (&train, None), out, args));
        s["config"]["pso"].clone()
    };
    // docs/simulation.md's settings: 200 particles, 20,000 iterations, constriction.
    let d = pso(&["--lags", "2,2", "--iterations", "2"], "defaults");
    assert_eq!(d["particles"], 200, "{d}");
    assert_eq!(d["inertia"]["kind"], "constriction", "{d}");
    let d = pso(
        &[
            "--lags",
            "2,2",
            "--iterations",
            "2",
            "--particles",
            "7",
            "--velocity",
            "inertia",
        ],
        "given",
    );
    assert_eq!(d["particles"], 7, "{d}");
    assert_eq!(d["inertia"]["kind"], "linear", "{d}");
    // LM starts from the paper's initial swarm, as before.
    let s = json_of(&mut train_ss(
        dir.path(),
        (&train, None),
        "lm",
        &["--lags", "2,2", "--method", "lm", "--iterations", "2"],
    ));
    assert_eq!(s["config"]["pso"]["particles"], 45, "{}", s["config"]);
}

#[test]
fn a_state_space_fit_lowers_its_simulation_error_and_predict_replays_its_free_run() {
    let dir = tempfile::tempdir().unwrap();
    let (train, test) = (dir.path().join("train.csv"), dir.path().join("test.csv"));
    std::fs::write(&train, series_csv(300)).unwrap();
    std::fs::write(&test, series_csv(160)).unwrap();
    let s = json_of(&mut train_ss(
        dir.path(),
        (&train, Some(&test)),
        "run",
        &[
            "--lags",
            "2,2",
            "--hidden",
            "4",
            "--velocity",
            "constriction",
            "--init-range=-0.05:0.05",
            "--particles",
            "30",
            "--iterations",
            "150",
        ],
    ));
    let curve = common::convergence(&dir.path().join("run"));
    assert!(
        curve.last() < curve.first(),
        "the simulation error falls: {curve:?}"
    );
    assert_eq!(s["config"]["fit"]["mode"], "simulation", "the default fit");
    assert_eq!(
        s["params"],
        4 + 2 + 2 + 2 * 5 + (4 * 4 + 2 * 5) + (4 * 3 + 5)
    );
    assert!(dir.path().join("run/free-run-y.svg").exists());
    let model = dir.path().join("run/model.json");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&model).unwrap()).unwrap();
    assert_eq!(m["state_space"]["hidden"], 4);
    assert_eq!(
        predicted_free_run_rms(dir.path(), &model, &test),
        rms(&s, "network", "free_run"),
        "predict simulates the test record as the report did"
    );
}

#[test]
fn a_state_space_fit_is_the_same_on_every_thread_count_and_resumes_to_the_same_bits() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("series.csv");
    std::fs::write(&data, series_csv(300)).unwrap();
    let flags = [
        "--lags",
        "2,2",
        "--split",
        "halves",
        "--horizon",
        "30",
        "--particles",
        "20",
        "--iterations",
        "60",
        "--seed",
        "5",
    ];
    let run = |out: &str, extra: &[&str]| {
        json_of(&mut train_ss(
            dir.path(),
            (&data, None),
            out,
            &[&flags[..], extra].concat(),
        ))
    };
    let one = run("one", &["--threads", "1"]);
    let two = run("two", &["--threads", "2"]);
    assert_eq!(one["final_e_t"], two["final_e_t"]);
    assert_eq!(one["narx"], two["narx"]);
    let o = train_ss(
        dir.path(),
        (&data, None),
        "sliced",
        &[&flags[..], &["--stop-after", "25", "--quiet"]].concat(),
    )
    .output()
    .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let sliced = dir.path().join("sliced").display().to_string();
    let resumed = run("sliced", &["--resume", &sliced]);
    assert_eq!(resumed["final_e_t"], one["final_e_t"]);
}

#[test]
fn lm_descends_a_state_space_model_from_its_realisation_and_predict_replays_it() {
    let dir = tempfile::tempdir().unwrap();
    let (train, test) = (dir.path().join("train.csv"), dir.path().join("test.csv"));
    std::fs::write(&train, series_csv(300)).unwrap();
    std::fs::write(&test, series_csv(160)).unwrap();
    let fit = |out: &str, extra: &[&str]| {
        json_of(&mut train_ss(
            dir.path(),
            (&train, Some(&test)),
            out,
            &[&["--lags", "2,2", "--hidden", "4", "--method", "lm"], extra].concat(),
        ))
    };
    let s = fit("lm", &["--iterations", "20", "--validation-split", "0"]);
    let curve = common::convergence(&dir.path().join("lm"));
    assert_eq!(curve.len(), 21, "twenty epochs from the realisation");
    assert!(
        curve.windows(2).all(|w| w[1] <= w[0]) && curve[20] < 0.5 * curve[0],
        "every accepted step lowers the simulation error: {curve:?}"
    );
    assert!(
        rms(&s, "network", "free_run") < rms(&s, "arx", "free_run"),
        "the fitted model simulates the test record better than its ARX start"
    );
    let model = dir.path().join("lm/model.json");
    assert_eq!(
        predicted_free_run_rms(dir.path(), &model, &test),
        rms(&s, "network", "free_run")
    );
    // LM on a time series stops early on the latest training rows by default.
    let stopped = fit("es", &["--iterations", "200", "--patience", "2"]);
    assert!(stopped["kept_epoch"].is_u64(), "{stopped}");
}

#[test]
fn pso_lm_polishes_a_state_space_swarm_below_the_swarm_alone() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("series.csv");
    std::fs::write(&data, series_csv(300)).unwrap();
    let fit = |out: &str, method: &[&str]| {
        json_of(&mut train_ss(
            dir.path(),
            (&data, None),
            out,
            &[
                &[
                    "--lags",
                    "2,2",
                    "--split",
                    "halves",
                    "--hidden",
                    "4",
                    "--particles",
                    "20",
                    "--iterations",
                    "40",
                ],
                method,
            ]
            .concat(),
        ))
    };
    let pso = fit("pso", &["--method", "pso"]);
    let hybrid = fit(
        "hybrid",
        &[
            "--method",
            "pso-lm",
            "--polish-every",
            "20",
            "--polish-steps",
            "10",
        ],
    );
    let (e_pso, e_hybrid) = (
        pso["final_e_t"].as_f64().unwrap(),
        hybrid["final_e_t"].as_f64().unwrap(),
    );
    assert!(e_hybrid < 0.5 * e_pso, "{e_hybrid} against PSO's {e_pso}");
    assert_eq!(hybrid["config"]["polish"]["every"], 20);
}

#[test]
fn state_space_settings_are_checked_and_named() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("series.csv");
    std::fs::write(&data, series_csv(120)).unwrap();
    let cases: [(&[&str], &str); 9] = [
        (&[], "--model: a state-space model is of a time series"),
        (&["--lags", "3,2"], "--lags: a state-space model's encoder"),
        (
            &["--lags", "2,2", "--states", "1"],
            "--states: the ARX realisation",
        ),
        (
            &["--lags", "2,2", "--hidden", "0"],
            "--hidden: must be at least 1",
        ),
        (
            &["--lags", "2,2", "--method", "bp"],
            "--method: a state-space model is fitted by a swarm (pso, pso-lm, clpso) or lm",
        ),
        (
            &["--lags", "2,2", "--model", "arx"],
            "--model: expected net, narx-linear or ss",
        ),
        (&["--lags", "2,2", "--init-from-arx"], "--init-from"),
        (
            &["--lags", "2,2", "--weight-decay", "0.1"],
            "--weight-decay: weight decay is for --method lm on a simulation error",
        ),
        (
            &["--lags", "2,2", "--method", "lm", "--weight-decay", "-1"],
            "--weight-decay: must be a finite number ≥ 0, got -1",
        ),
    ];
    for (flags, message) in cases {
        refused(
            train_ss(dir.path(), (&data, None), "bad", flags).args(["--split", "halves"]),
            message,
        );
    }
    // The state-space settings on a network.
    refused(
        psonn()
            .args(["train", "--backend", "cpu", "--hidden", "4"])
            .args([
                "--lags",
                "1,1",
                "--layers",
                "2,3,1",
                "--inputs",
                "u",
                "--outputs",
                "y",
            ])
            .arg("--data")
            .arg(&data),
        "--hidden: is a setting of --model ss",
    );
}

#[test]
fn a_held_out_part_selects_the_model_and_a_resumed_run_keeps_the_same_one() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("series.csv");
    std::fs::write(&data, series_csv(300)).unwrap();
    let flags = [
        "--lags",
        "2,2",
        "--split",
        "halves",
        "--validation-split",
        "0.3",
        "--init-range=-0.2:0.2",
        "--particles",
        "20",
        "--iterations",
        "230",
        "--seed",
        "3",
    ];
    let run = |out: &str, extra: &[&str]| {
        json_of(&mut train_ss(
            dir.path(),
            (&data, None),
            out,
            &[&flags[..], extra].concat(),
        ))
    };
    let whole = run("whole", &[]);
    let kept = whole["kept_epoch"]
        .as_u64()
        .expect("the selected iteration");
    assert!(kept <= 230 && (kept % 50 == 0 || kept == 230), "{kept}");
    let curve = common::convergence(&dir.path().join("whole"));
    let e_t = whole["final_e_t"].as_f64().unwrap();
    assert!(
        (e_t - curve[kept as usize]).abs() < 1e-12,
        "the kept model's E_T: {e_t} against {curve:?}"
    );
    // Paused past two checks, then resumed: the same model.
    let o = train_ss(
        dir.path(),
        (&data, None),
        "sliced",
        &[&flags[..], &["--stop-after", "120", "--quiet"]].concat(),
    )
    .output()
    .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.path().join("sliced/selection.json").exists());
    let sliced = dir.path().join("sliced").display().to_string();
    let resumed = run("sliced", &["--resume", &sliced]);
    assert_eq!(resumed["kept_epoch"], whole["kept_epoch"]);
    assert_eq!(resumed["narx"], whole["narx"]);
    refused(
        &mut train_ss(
            dir.path(),
            (&data, None),
            "bad",
            &[&flags[..], &["--patience", "3"]].concat(),
        ),
        "--patience: a swarm runs every iteration",
    );
}
