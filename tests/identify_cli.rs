//! `psonn identify` through the real binary: the choice on held-out blocks of the estimation
//! part, the test part that decides nothing, disqualification, determinism over threads and
//! backends, resuming from the cached folds, and the input it refuses.

mod common;

use std::path::Path;

use common::{json_of, linear_record, psonn, refused, series_csv};

/// A cheap nonlinear candidate: a NARX net fitted on its simulation error by a small swarm.
const SMALL_NARX: &str = "narx=--lags 2,2 --layers 4,4,1 --fit simulation --velocity constriction --particles 16 --iterations 60";

/// `psonn identify` on the u, y columns of `data` into `out`, its summary on stdout; the
/// linear grid and `extra`.
fn identify(data: &Path, out: &Path, extra: &[&str]) -> assert_cmd::Command {
    let mut cmd = identify_printing(data, out, extra);
    cmd.arg("--json");
    cmd
}

/// `identify` without `--json`: its lines on stdout.
fn identify_printing(data: &Path, out: &Path, extra: &[&str]) -> assert_cmd::Command {
    let mut cmd = psonn();
    cmd.args([
        "identify",
        "--backend",
        "cpu",
        "--inputs",
        "u",
        "--outputs",
        "y",
    ])
    .arg("--data")
    .arg(data)
    .arg("--out")
    .arg(out)
    .args(["--grid", "linear"])
    .args(extra);
    cmd
}

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// The summary `psonn predict` prints for `model` on the record `data`, its files in `out`.
fn predicted(model: &Path, data: &Path, out: &Path) -> serde_json::Value {
    json_of(
        psonn()
            .args(["predict", "--json", "--model"])
            .arg(model)
            .arg("--data")
            .arg(data)
            .arg("--out")
            .arg(out),
    )
}

/// The free-run RMS `psonn predict` gives `model` on the record `data` (its first output).
fn predicted_free_run_rms(model: &Path, data: &Path, out: &Path) -> f64 {
    predicted(model, data, out)["free_run"][0]["rms"]
        .as_f64()
        .unwrap()
}

/// `psonn predict` with the files of `summary`'s `ensemble` (each as often as listed) on the
/// test record `test` gives the free-run RMS the summary reports for the chosen model.
fn predict_gives_the_test_figure(
    summary: &serde_json::Value,
    out: &Path,
    test: &Path,
    pred: &Path,
) {
    let mut predict = psonn();
    predict.args(["predict", "--json"]);
    for m in summary["ensemble"].as_array().unwrap() {
        let file = out.join(m.as_str().unwrap());
        assert!(file.is_file(), "{m} missing");
        predict.arg("--model").arg(file);
    }
    let p = json_of(predict.arg("--data").arg(test).arg("--out").arg(pred));
    let (reported, predicted) = (
        summary["test"][0]["rms"][0].as_f64().unwrap(),
        p["free_run"][0]["rms"].as_f64().unwrap(),
    );
    assert!(
        (reported - predicted).abs() <= 1e-9 * predicted.abs(),
        "summary {reported} against predict {predicted}"
    );
}

/// Every candidate's CV score, as written.
fn cv_scores(summary: &serde_json::Value) -> Vec<(String, Option<f64>)> {
    summary["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| (c["name"].as_str().unwrap().to_string(), c["cv"].as_f64()))
        .collect()
}

/// Two runs' summaries and `model.json` bytes: the same choice, the same CV scores, the same
/// model.
fn same_choice(
    (a, model_a): (serde_json::Value, Vec<u8>),
    (b, model_b): (serde_json::Value, Vec<u8>),
) {
    assert_eq!(a["chosen"]["name"], b["chosen"]["name"]);
    assert_eq!(cv_scores(&a), cv_scores(&b));
    assert_eq!(model_a, model_b, "the chosen model's weights differ");
}

/// The linear plant of [`linear_record`] seen through a sensor that reads at most `limit`.
fn saturating_record(n: usize, phase: f64, limit: f64) -> String {
    let mut s = String::from("u,y\n");
    for line in linear_record(n, 0.0, phase).lines().skip(1) {
        let (u, y) = line.split_once(',').unwrap();
        let y: f64 = y.parse().unwrap();
        s.push_str(&format!("{u},{}\n", y.min(limit)));
    }
    s
}

#[test]
fn with_saturation_an_output_that_saturates_in_the_estimation_part_is_held_at_its_limit_in_every_run_and_in_model_json(
) {
    let dir = tempfile::tempdir().unwrap();
    let est = write(dir.path(), "est.csv", &saturating_record(400, 0.0, 0.35));
    let test = write(dir.path(), "test.csv", &saturating_record(400, 1.3, 0.35));
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let flags = [&["--test-data", test.to_str().unwrap()][..], extra].concat();
        let s = json_of(&mut identify(&est, &out, &flags));
        let model: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("model.json")).unwrap())
                .unwrap();
        (out, s, model)
    };
    let (out, held, model) = run("held", &["--saturation"]);
    let limit = serde_json::json!([{ "output": "y", "max": 0.35 }]);
    assert_eq!(held["output_limits"], limit, "{}", held["output_limits"]);
    assert_eq!(model["output_limits"], limit);
    // predict holds the chosen model's run as identify did: the same test figure.
    let rms = predicted_free_run_rms(&out.join("model.json"), &test, &dir.path().join("p"));
    let reported = held["test"][0]["rms"][0].as_f64().unwrap();
    assert!(
        (rms - reported).abs() <= 1e-12 * rms,
        "{rms} against {reported}"
    );
    let rows = std::fs::read_to_string(dir.path().join("p").join("predictions.csv")).unwrap();
    let sims: Vec<f64> = rows
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
        .collect();
    assert!(sims.iter().all(|&v| v <= 0.35), "a run past the limit");
    assert!(sims.contains(&0.35), "the run never reaches the limit");
    let (_, unheld, model) = run("unheld", &[]);
    assert!(
        unheld.get("output_limits").is_none(),
        "without --saturation: {unheld}"
    );
    assert!(model.get("output_limits").is_none());
    assert!(unheld["test"][0]["rms"][0].as_f64().unwrap() > reported);
    // The blocks were scored on held runs: a run held toward a limit the measured output
    // never passes only comes closer to it.
    let (held_cv, unheld_cv) = (cv_scores(&held), cv_scores(&unheld));
    let pairs: Vec<(f64, f64)> = held_cv
        .iter()
        .zip(&unheld_cv)
        .filter_map(|((n, a), (m, b))| (n == m).then_some((*a)?).zip(*b))
        .collect();
    assert!(pairs.iter().all(|(a, b)| a <= b), "{pairs:?}");
    assert!(pairs.iter().any(|(a, b)| a < b), "{pairs:?}");
}

#[test]
fn a_linear_plant_is_answered_by_a_linear_model() {
    let dir = tempfile::tempdir().unwrap();
    let data = write(dir.path(), "rec.csv", &linear_record(400, 0.0, 0.0));
    let out = dir.path().join("id");
    let s = json_of(&mut identify(&data, &out, &["--candidate", SMALL_NARX]));
    assert_eq!(s["linear_chosen"], true, "{s}");
    assert!(s["verdict"]
        .as_str()
        .unwrap()
        .contains("a linear model is the answer"));
    assert_eq!(s["parts"]["estimation"], 200);
    assert_eq!(s["parts"]["blocks"].as_array().unwrap().len(), 4);
    // The chosen model is a file `psonn predict` loads, and it simulates the test part as the
    // summary says.
    let rms = predicted_free_run_rms(&out.join("model.json"), &data, &dir.path().join("pred"));
    assert!(rms < 1e-3, "{rms}");
    for f in [
        "candidates.csv",
        "report.md",
        "free-run-y.svg",
        "cv.svg",
        "cv/narx_s1-fold4.json",
        "cv/narx_s1-fold4.model.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
}

/// `series_csv(n)` with each data row's u and y (as written) replaced by `row(line, u, y)`.
fn rewritten(n: usize, row: impl Fn(usize, &str, &str) -> String) -> String {
    series_csv(n)
        .lines()
        .enumerate()
        .map(|(i, l)| match (i, l.split_once(',')) {
            (0, _) | (_, None) => format!("{l}\n"),
            (_, Some((u, y))) => format!("{}\n", row(i, u, y)),
        })
        .collect()
}

#[test]
fn poisoning_the_test_part_does_not_change_the_chosen_model() {
    let dir = tempfile::tempdir().unwrap();
    let data = write(dir.path(), "est.csv", &series_csv(360));
    let clean = write(dir.path(), "test.csv", &series_csv(200));
    // The same test inputs with outputs no model could follow.
    let poisoned = rewritten(200, |i, u, _| {
        format!("{u},{}", if i % 7 < 3 { 40.0 } else { -25.0 })
    });
    let poisoned = write(dir.path(), "poisoned.csv", &poisoned);
    let run = |test: &Path, name: &str| {
        let out = dir.path().join(name);
        let s = json_of(
            identify(&data, &out, &["--candidate", SMALL_NARX])
                .arg("--test-data")
                .arg(test),
        );
        (s, std::fs::read(out.join("model.json")).unwrap())
    };
    let (a, b) = (run(&clean, "clean"), run(&poisoned, "poisoned"));
    // The test figures do see the poison.
    assert_ne!(a.0["test"][0]["rms"], b.0["test"][0]["rms"]);
    same_choice(a, b);
}

#[test]
fn a_test_part_outside_the_estimation_range_is_named_and_predict_names_it_too() {
    let dir = tempfile::tempdir().unwrap();
    let data = write(dir.path(), "est.csv", &series_csv(360));
    // The same series with its inputs doubled: u passes the estimation part's range.
    let wide = rewritten(200, |_, u, y| {
        format!("{},{y}", 2.0 * u.parse::<f64>().unwrap())
    });
    let wide = write(dir.path(), "wide.csv", &wide);
    let out = dir.path().join("id");
    let s = json_of(identify(&data, &out, &[]).arg("--test-data").arg(&wide));
    let outside = s["parts"]["test_outside_range"].as_array().unwrap();
    assert_eq!(outside.len(), 1, "{outside:?}");
    assert_eq!(outside[0]["column"], "u");
    let rows = outside[0]["rows"].as_u64().unwrap();
    assert!(rows > 0 && rows < 200, "{rows}");
    assert_eq!(outside[0]["of"], 200);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains(&format!(
            "The test part leaves the estimation part's range (by more than 1 % of its span): u in {rows} of 200 rows"
        )),
        "{report}"
    );
    // The chosen model names the same rows on the same record, read from its regressors' ranges.
    let p = predicted(&out.join("model.json"), &wide, &dir.path().join("pred"));
    assert_eq!(p["outside_range"], s["parts"]["test_outside_range"]);
    // The estimation part as its own test part is inside every range.
    let inside = json_of(
        identify(&data, &dir.path().join("inside"), &[])
            .arg("--test-data")
            .arg(&data),
    );
    assert_eq!(inside["parts"]["test_outside_range"], serde_json::json!([]));
}

#[test]
fn a_candidate_whose_free_run_leaves_the_measured_range_is_disqualified_and_named() {
    let dir = tempfile::tempdir().unwrap();
    let data = write(dir.path(), "rec.csv", &series_csv(400));
    let out = dir.path().join("id");
    // Two random particles of a wide network, one iteration: its free run is far outside.
    let wild = "wild=--lags 1,1 --layers 2,10,1 --init-range=-30:30 --bounds=-30:30 --particles 2 --iterations 1";
    let s = json_of(&mut identify(&data, &out, &["--candidate", wild]));
    let c = s["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "wild/s1")
        .unwrap()
        .clone();
    assert!(c["cv"].is_null(), "{c}");
    let reasons: Vec<&str> = c["folds"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|f| f["Err"]["reason"].as_str())
        .collect();
    assert!(
        reasons
            .iter()
            .any(|r| *r == "left-range" || *r == "not-a-number"),
        "{c}"
    );
    assert_ne!(s["chosen"]["name"], "wild/s1");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("| wild/s1 | disqualified (fold"),
        "{report}"
    );
    let csv = std::fs::read_to_string(out.join("candidates.csv")).unwrap();
    assert!(csv.contains("left the measured range") || csv.contains("not a number"));
}

#[test]
fn the_same_seed_chooses_the_same_model_on_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let data = write(dir.path(), "rec.csv", &series_csv(360));
    let run = |threads: &str| {
        let out = dir.path().join(format!("t{threads}"));
        let s = json_of(&mut identify(
            &data,
            &out,
            &[
                "--candidate",
                SMALL_NARX,
                "--threads",
                threads,
                "--seed",
                "7",
            ],
        ));
        (s, std::fs::read(out.join("model.json")).unwrap())
    };
    same_choice(run("1"), run("2"));
}

/// identify with `candidate` (and `extra` flags) beside the linear grid on `series_csv(rows)`, on
/// the CPU and the GPU backend: the same choice, CV scores and model, where the GPU is
/// bit-identical (skipped, saying so, elsewhere). Returns the CPU's summary where it ran.
fn gpu_chooses_what_the_cpu_chooses(
    rows: usize,
    candidate: &str,
    extra: &[&str],
) -> Option<serde_json::Value> {
    let agreement = common::skips::gpu_adapter("identify on the GPU backend")?;
    if !common::skips::bit_identical(agreement, "identify's choice, bit for bit") {
        return None;
    }
    let dir = tempfile::tempdir().unwrap();
    let data = write(dir.path(), "rec.csv", &series_csv(rows));
    let run = |backend: &str| {
        let out = dir.path().join(backend);
        let s = json_of(
            identify(&data, &out, &[&["--candidate", candidate], extra].concat())
                .args(["--backend", backend]),
        );
        (s, std::fs::read(out.join("model.json")).unwrap())
    };
    let cpu = run("cpu");
    let summary = cpu.0.clone();
    same_choice(cpu, run("gpu"));
    Some(summary)
}

#[test]
fn the_gpu_backend_chooses_what_the_cpu_backend_chooses() {
    gpu_chooses_what_the_cpu_chooses(360, SMALL_NARX, &[]);
}

#[test]
fn the_gpu_backend_batches_a_fits_folds_and_seeds_and_a_chosen_means_refits_as_the_cpu_runs_them() {
    // Two seeds of a NARX network with a linear path: its eight block fits run as one batch on
    // the GPU, and the mean of its two seeds is chosen, so their refits run as one batch too.
    let chosen = gpu_chooses_what_the_cpu_chooses(
        360,
        "nl=--model narx-linear --lags 2,2 --layers 4,3,1 --fit simulation --velocity constriction --particles 16 --iterations 100",
        // Orders past 5 simulate this series' blocks better than the mean (ARX-6, CV 0.229).
        &["--budget", "2", "--max-order", "5"],
    );
    if let Some(s) = chosen {
        assert_eq!(s["chosen"]["name"], "nl/mean", "{}", s["chosen"]);
    }
}

#[test]
fn the_gpu_backend_batches_a_one_step_fits_folds_and_seeds_each_on_its_own_rows_as_the_cpu_runs_them(
) {
    // Two seeds of a NARX network on the one-step error: its eight block fits, each on its own
    // fold's lagged samples, run as one batch on the GPU.
    gpu_chooses_what_the_cpu_chooses(
        360,
        "os=--lags 2,2 --layers 4,4,1 --fit one-step --velocity constriction --particles 16 --iterations 60",
        &["--budget", "2"],
    );
}

#[test]
fn the_gpu_backend_chooses_what_the_cpu_backend_chooses_with_state_space_fits_past_a_cpu_drivers_loop_cap(
) {
    // 800 estimation rows: each block fit simulates about 600 steps of the 3-state model, which a
    // CPU driver's loop cap cuts into three segments (up to 237 steps each).
    gpu_chooses_what_the_cpu_chooses(
        1600,
        "ss=--model ss --lags 3,3 --hidden 10 --velocity constriction --particles 8 --iterations 20",
        &[],
    );
}

#[test]
fn a_second_run_into_the_same_folder_takes_each_fold_score_from_its_cache() {
    let dir = tempfile::tempdir().unwrap();
    let data = write(dir.path(), "rec.csv", &linear_record(400, 0.0, 0.0));
    let out = dir.path().join("id");
    json_of(&mut identify(&data, &out, &[]));
    // A cached score, altered: the second run reads it instead of fitting again.
    let cached = out.join("cv").join("oe_2-fold3.json");
    let mut record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cached).unwrap()).unwrap();
    record["score"]["Ok"]["score"] = serde_json::json!(123.0);
    std::fs::write(&cached, record.to_string()).unwrap();
    let s = json_of(&mut identify(&data, &out, &[]));
    let oe2 = s["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "oe-2")
        .unwrap()
        .clone();
    assert_eq!(oe2["folds"][2]["Ok"]["score"], 123.0, "{oe2}");
    // A different record does not match the cache's key: every fold is fitted again.
    let other = write(dir.path(), "other.csv", &linear_record(400, 1.0, 0.5));
    let s = json_of(&mut identify(&other, &out, &[]));
    let oe2 = &s["candidates"].as_array().unwrap()[3];
    assert_eq!(oe2["name"], "oe-2");
    assert_ne!(oe2["folds"][2]["Ok"]["score"], 123.0);
}

#[test]
fn shards_on_one_folder_score_every_block_fit_once_and_the_run_after_them_chooses_as_one_run_does()
{
    let dir = tempfile::tempdir().unwrap();
    let data = write(dir.path(), "rec.csv", &series_csv(360));
    let flags = ["--candidate", SMALL_NARX, "--seed", "3"];
    let whole = dir.path().join("whole");
    let alone = json_of(&mut identify(&data, &whole, &flags));
    assert_eq!(alone["from_cache"], 0);
    let shared = dir.path().join("shared");
    let shares: Vec<serde_json::Value> = ["0/3", "1/3", "2/3"]
        .iter()
        .map(|s| json_of(identify(&data, &shared, &flags).args(["--shard", s])))
        .collect();
    let total = alone["block_fits"].as_u64().unwrap();
    assert_eq!(
        shares
            .iter()
            .map(|s| s["block_fits"].as_u64().unwrap())
            .sum::<u64>(),
        total,
        "the shards divide the block fits: {shares:?}"
    );
    assert!(shares
        .iter()
        .all(|s| s["from_cache"] == 0 && s["total_block_fits"] == total));
    assert!(
        !shared.join("model.json").exists(),
        "a shard chooses nothing"
    );
    let after = json_of(&mut identify(&data, &shared, &flags));
    assert_eq!(
        after["from_cache"], total,
        "every score came from the shards"
    );
    same_choice(
        (alone, std::fs::read(whole.join("model.json")).unwrap()),
        (after, std::fs::read(shared.join("model.json")).unwrap()),
    );
    refused(
        &mut identify(&data, &shared, &["--shard", "3/3"]),
        "--shard: expected I/N with 0 ≤ I < N",
    );
}

#[test]
fn a_chosen_seed_mean_is_handed_over_as_its_seeds_and_predict_gives_its_test_figure() {
    let dir = tempfile::tempdir().unwrap();
    let text = series_csv(360);
    let data = write(dir.path(), "rec.csv", &text);
    // The record's second half, the test part identify cuts from it.
    let test = rows_from(dir.path(), "test.csv", &text, 181, 361);
    let out = dir.path().join("id");
    let ss = "ss=--model ss --lags 2,2 --hidden 4 --method lm --validation-split 0 --iterations 20";
    let s = json_of(&mut identify(
        &data,
        &out,
        &["--candidate", ss, "--budget", "3", "--seed", "7"],
    ));
    let rows = s["candidates"].as_array().unwrap();
    let row = |name: &str| rows.iter().find(|c| c["name"] == name).unwrap();
    let mean = row("ss/mean");
    assert!(
        mean["flags"]
            .as_str()
            .unwrap()
            .ends_with("(the mean of ss/s7, ss/s8, ss/s9)"),
        "{mean}"
    );
    // On every block the mean's run is no further from the measured one than its seeds' are
    // on average (the RMS of a mean is at most the mean of the RMSs).
    for k in 0..4 {
        let fold = |c: &serde_json::Value| c["folds"][k]["Ok"]["score"].as_f64().unwrap();
        let seeds = ["ss/s7", "ss/s8", "ss/s9"].map(|n| fold(row(n)));
        assert!(
            fold(mean) <= seeds.iter().sum::<f64>() / 3.0 + 1e-12,
            "block {k}"
        );
    }
    assert_eq!(s["chosen"]["name"], "ss/mean", "{}", s["verdict"]);
    let members = s["ensemble"].as_array().unwrap();
    assert_eq!(members.len(), 3);
    predict_gives_the_test_figure(&s, &out, &test, &dir.path().join("pred"));
    // Without the means the best single seed is chosen, and nothing is in ensemble/.
    let single = dir.path().join("single");
    let s = json_of(&mut identify(
        &data,
        &single,
        &[
            "--candidate",
            ss,
            "--budget",
            "3",
            "--seed",
            "7",
            "--no-ensemble",
        ],
    ));
    assert_eq!(s["chosen"]["name"], "ss/s7", "{}", s["verdict"]);
    assert!(s["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .all(|c| !c["name"].as_str().unwrap().ends_with("/mean")));
    assert!(!single.join("ensemble").exists());
}

/// Lines `from..to` of a CSV text (line 0 is its header), under the header, as a file.
fn rows_from(dir: &Path, name: &str, text: &str, from: usize, to: usize) -> std::path::PathBuf {
    let lines: Vec<&str> = text.lines().collect();
    write(
        dir,
        name,
        &format!("{}\n{}\n", lines[0], lines[from..to].join("\n")),
    )
}

#[test]
fn a_selected_ensemble_is_handed_over_once_per_draw_and_predict_gives_its_test_figure() {
    // On this nonlinear series no linear model fits well, and the mean of two OE orders
    // simulates the held-out blocks better than either (each block scored by the members drawn
    // on the others).
    let dir = tempfile::tempdir().unwrap();
    let text = series_csv(720);
    let data = write(dir.path(), "rec.csv", &text);
    let test = rows_from(dir.path(), "test.csv", &text, 361, 721);
    let out = dir.path().join("id");
    // Orders 1–5: with more, ARX-6 alone scores below their mean (0.341).
    let s = json_of(&mut identify(
        &data,
        &out,
        &["--seed", "1", "--max-order", "5"],
    ));
    assert_eq!(s["chosen"]["name"], "ensemble/selected", "{}", s["verdict"]);
    // A mean of linear models is linear; the best single linear candidate is reported beside.
    assert_eq!(s["linear_chosen"], true);
    assert!(s["best_linear"]["name"]
        .as_str()
        .unwrap()
        .starts_with("oe-"));
    let chosen_cv = s["chosen"]["cv"].as_f64().unwrap();
    assert!(chosen_cv < s["best_linear"]["cv"].as_f64().unwrap());
    let members = s["ensemble"].as_array().unwrap();
    assert!(members.len() >= 2, "{members:?}");
    predict_gives_the_test_figure(&s, &out, &test, &dir.path().join("pred"));
}

#[test]
fn a_refit_whose_free_run_leaves_the_measured_range_on_the_estimation_part_is_not_handed_over() {
    // Here OE-5 scores on every block, but refitted on the whole estimation part it runs
    // away there; it and the mean it is drawn into become ineligible, and the choice is made
    // again from the estimation part alone.
    let dir = tempfile::tempdir().unwrap();
    let text = series_csv(360);
    let data = write(dir.path(), "rec.csv", &text);
    let estimation = rows_from(dir.path(), "est.csv", &text, 1, 181);
    let out = dir.path().join("id");
    // Orders 1–5, of which OE-5 is the one whose refit runs away (ARX-6 would be chosen first).
    let s = json_of(&mut identify(
        &data,
        &out,
        &["--seed", "1", "--max-order", "5"],
    ));
    let refused: Vec<&serde_json::Value> = s["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| {
            c["ineligible"]
                .as_str()
                .is_some_and(|w| w.contains("refitted on the whole estimation part"))
        })
        .collect();
    assert!(
        !refused.is_empty(),
        "no refit was refused: {}",
        s["verdict"]
    );
    for c in &refused {
        assert_ne!(s["chosen"]["name"], c["name"]);
    }
    let p = predicted(
        &out.join("model.json"),
        &estimation,
        &dir.path().join("pred"),
    );
    assert!(p["free_run"][0].get("diverged").is_none(), "{p}");
}

#[test]
fn a_state_space_refit_that_kept_its_arx_start_is_not_handed_over_and_the_linear_model_answers() {
    // On the cascaded tanks this LM fit's seed (early stopping on the latest 15 % of the rows it
    // fits) moved off its ARX-3 start on three blocks and scored below every ARX and OE model
    // of orders 1-3; refitted on the whole estimation part it keeps epoch 0, the ARX-3
    // realisation, which is not the fit the blocks scored.
    let dir = tempfile::tempdir().unwrap();
    let records = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/sysid");
    let validation = records.join("cascaded_tanks_validation.csv");
    let out = dir.path().join("id");
    let s = json_of(&mut identify(
        &records.join("cascaded_tanks_estimation.csv"),
        &out,
        &[
            "--test-data",
            validation.to_str().unwrap(),
            "--seed",
            "29",
            "--max-order",
            "3",
            "--no-ensemble",
            "--candidate",
            "ss3=--model ss --lags 3,3 --hidden 10 --method lm",
        ],
    ));
    let ss = s["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "ss3/s29")
        .unwrap();
    assert!(
        ss["cv"].as_f64().unwrap() < s["best_linear"]["cv"].as_f64().unwrap(),
        "{s}"
    );
    assert!(
        ss["ineligible"]
            .as_str()
            .is_some_and(|w| w.contains("its early stopping kept epoch 0")),
        "{ss}"
    );
    assert_eq!(s["linear_chosen"], true, "{}", s["verdict"]);
    assert!(
        s["verdict"]
            .as_str()
            .unwrap()
            .ends_with("the one nonlinear candidate that scored below it on the held-out blocks was not eligible"),
        "{}",
        s["verdict"]
    );
}

#[test]
fn bad_settings_are_refused_before_any_fit_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let data = write(dir.path(), "rec.csv", &linear_record(400, 0.0, 0.0));
    let out = dir.path().join("id");
    refused(&mut identify(&data, &out, &["--folds", "1"]), "--folds");
    refused(
        &mut identify(&data, &out, &["--candidate", "x=--lags 1,1 --seed 3"]),
        "--seed is set by identify",
    );
    refused(
        &mut identify(&data, &out, &["--candidate", "x=--lags 1,1 --particles 0"]),
        "'x/s1'",
    );
    refused(
        &mut identify(&data, &out, &["--candidate", "x=--layers 2,3,1"]),
        "needs --lags",
    );
    refused(&mut identify(&data, &out, &["--budget", "0"]), "--budget");
    refused(&mut identify(&data, &out, &["--grid", "huge"]), "--grid");
    refused(
        &mut identify(&data, &out, &["--max-order", "0"]),
        "--max-order",
    );
    assert!(!out.exists(), "a refused run wrote its folder");
}

#[test]
fn the_linear_orders_too_long_for_a_short_records_blocks_are_left_out_and_named() {
    // 290 rows: 145 estimate, four blocks of 36 rows; order n needs n + 30 rows a block.
    let dir = tempfile::tempdir().unwrap();
    let data = write(dir.path(), "rec.csv", &linear_record(290, 0.0, 0.0));
    let out = dir.path().join("id");
    let s = json_of(&mut identify(&data, &out, &["--max-order", "8"]));
    let left: Vec<(&str, &str, u64)> = s["left_out"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| {
            let name = l["name"].as_str().unwrap();
            (
                name,
                l["reason"].as_str().unwrap(),
                l["needs"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        left,
        [
            ("arx-7", "lags", 37),
            ("oe-7", "lags", 37),
            ("arx-8", "lags", 38),
            ("oe-8", "lags", 38)
        ]
    );
    let names: Vec<&str> = s["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert!(
        names.contains(&"oe-6") && !names.contains(&"arx-7"),
        "{names:?}"
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("| arx-7 | its lags leave too few rows to score: it needs blocks of 37 rows, the blocks hold 36 |"),
        "{report}"
    );
    // Without --json the CLI names them on one line (the run again, from its cache).
    let printed = identify_printing(&data, &out, &["--max-order", "8"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&printed.stdout);
    assert!(
        stdout.contains("left out of this record: arx-7, oe-7, arx-8, oe-8 (their lags leave too few rows to score in blocks of 36 rows)"),
        "{stdout}"
    );
}

#[test]
fn a_record_too_short_for_the_blocks_or_missing_a_column_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let short = write(dir.path(), "short.csv", &linear_record(80, 0.0, 0.0));
    let out = dir.path().join("id");
    refused(
        &mut identify(&short, &out, &[]),
        "40 estimation rows make 4 blocks of 10 rows",
    );
    let data = write(dir.path(), "rec.csv", &linear_record(400, 0.0, 0.0));
    let mut cmd = identify(&data, &out, &[]);
    cmd.args(["--outputs", "nope"]);
    refused(&mut cmd, "nope");
}

#[test]
fn the_reported_test_figure_is_what_psonn_predict_gives_the_chosen_model() {
    let dir = tempfile::tempdir().unwrap();
    let data = write(dir.path(), "est.csv", &series_csv(400));
    let test = write(dir.path(), "test.csv", &series_csv(240));
    let out = dir.path().join("id");
    // Lags 3,3: its free run starts a row later than a linear model's of order 2.
    let narx3 = "narx3=--lags 3,3 --layers 6,6,1 --fit simulation --velocity constriction --particles 24 --iterations 200";
    let s = json_of(
        identify(&data, &out, &["--candidate", narx3])
            .arg("--test-data")
            .arg(&test),
    );
    assert_eq!(s["chosen"]["name"], "narx3/s1", "{}", s["verdict"]);
    let reported = s["test"][0]["rms"][0].as_f64().unwrap();
    let predicted =
        predicted_free_run_rms(&out.join("model.json"), &test, &dir.path().join("pred"));
    assert!(
        (reported - predicted).abs() <= 1e-9 * predicted.abs().max(1e-12),
        "summary {reported} against predict {predicted}"
    );
}
