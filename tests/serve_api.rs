//! `psonn serve` against a real server on a random loopback port: submit, poll, stream, result,
//! cancel, restart mid-job, refusals with the CLI's messages, the token, a bounded load test.

mod common;
mod serve;

use serde_json::Value;

use common::{linear_record, psonn};
use serve::Server;

/// The weights of a finished train job.
fn weights(result: &Value) -> Vec<f64> {
    result["model"]["weights"]
        .as_array()
        .expect("model weights")
        .iter()
        .map(|w| w.as_f64().unwrap())
        .collect()
}

/// The weights of the same training run by the CLI.
fn cli_weights(args: &[&str]) -> Vec<f64> {
    let dir = tempfile::tempdir().unwrap();
    let o = psonn()
        .args(["train", "--backend", "cpu", "--quiet", "--out"])
        .arg(dir.path())
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let model: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("model.json")).unwrap())
            .unwrap();
    model["weights"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_f64().unwrap())
        .collect()
}

#[test]
fn a_train_job_streams_progress_and_ends_with_the_cli_result() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let id = server.submit(r#"{"kind": "train", "iterations": 400, "seed": 9}"#);
    let events = server.events(id);
    assert_eq!(events[0].0, "state", "the stream opens with the state");
    assert!(events.iter().any(|(e, _)| e == "progress"), "{events:?}");
    let (last, data) = events.last().unwrap();
    assert_eq!(
        (last.as_str(), data["state"].as_str()),
        ("state", Some("finished"))
    );
    let job = server.get(&format!("/v1/jobs/{id}"));
    assert_eq!(job["progress"]["done"], 400);
    let result = server.get(&format!("/v1/jobs/{id}/result"));
    assert_eq!(result["summary"]["iterations"], 400);
    assert_eq!(
        weights(&result),
        cli_weights(&["--iterations", "400", "--seed", "9"])
    );
    let files = result["files"].as_array().unwrap();
    assert!(files.iter().any(|f| f == "convergence.csv"), "{files:?}");
}

#[test]
fn every_job_kind_runs_through_the_service() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let jobs = [
        r#"{"kind": "sweep", "particles": [10, 20], "hidden": "4", "seeds": 1, "iterations": 30}"#,
        r#"{"kind": "reproduce", "seeds": 1, "iterations": 20, "particles": 8}"#,
        r#"{"kind": "tune", "plant": "scara", "joint": "1", "iterations": 20, "particles": 8}"#,
        r#"{"kind": "tune", "plant": "press", "iterations": 2, "particles": 4}"#,
        r#"{"kind": "train", "method": "lm", "iterations": 20, "mu": 0.01}"#,
        r#"{"kind": "train", "method": "pso-lm", "iterations": 60, "polish_every": 30, "polish_steps": 5}"#,
        r#"{"kind": "train", "method": "bp", "bp_step": "fixed", "learning_rate": 0.1, "iterations": 50}"#,
        r#"{"kind": "sweep", "method": "bp", "particles": "10", "hidden": "4", "seeds": 1, "iterations": 30}"#,
    ];
    let ids: Vec<i64> = jobs.iter().map(|j| server.submit(j)).collect();
    for (id, body) in ids.iter().zip(jobs) {
        let job = server.wait_end(*id, 300);
        assert_eq!(job["state"], "finished", "{body}: {job}");
        let result = server.get(&format!("/v1/jobs/{id}/result"));
        assert!(!result["summary"].is_null(), "{body}: {result}");
    }
}

/// Forty samples of the line y = 3 + 2u, as CSV.
fn line_csv() -> String {
    let mut csv = String::from("u,y\n");
    for i in 0..40 {
        let u = i as f64 / 4.0;
        csv.push_str(&format!("{u},{}\n", 3.0 + 2.0 * u));
    }
    csv
}

#[test]
fn inline_csv_data_trains_a_model_in_physical_units() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let csv = line_csv();
    let body = serde_json::json!({
        "kind": "train", "data_csv": csv, "inputs": "u", "outputs": "y",
        "layers": "1,4,1", "iterations": 100,
    });
    let id = server.submit(&body.to_string());
    assert_eq!(server.wait_end(id, 60)["state"], "finished");
    let result = server.get(&format!("/v1/jobs/{id}/result"));
    assert_eq!(result["model"]["inputs"][0]["name"], "u");
    let job = server.get(&format!("/v1/jobs/{id}"));
    assert_eq!(job["request"]["data_csv"], "<inline, data.csv>");
    assert_eq!(
        result["summary"]["data_source"], "data.csv",
        "the server's folders stay private"
    );
}

#[test]
fn a_predict_job_runs_a_stored_model_or_an_ensemble_on_inline_data_as_the_cli_does() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let csv = line_csv();
    let models: Vec<String> = (1..=2)
        .map(|seed| {
            let body = serde_json::json!({
                "kind": "train", "data_csv": csv, "inputs": "u", "outputs": "y",
                "layers": "1,4,1", "iterations": 50, "seed": seed,
            });
            let id = server.submit(&body.to_string());
            assert_eq!(server.wait_end(id, 60)["state"], "finished");
            server.get(&format!("/v1/jobs/{id}/result"))["model"].to_string()
        })
        .collect();
    let data = "u\n0.5\n1.25\n7\n";
    let cli_dir = tempfile::tempdir().unwrap();
    let mut cli_args: Vec<std::path::PathBuf> = Vec::new();
    for (k, m) in models.iter().enumerate() {
        let path = cli_dir.path().join(format!("m{k}.json"));
        std::fs::write(&path, m).unwrap();
        cli_args.push(path);
    }
    std::fs::write(cli_dir.path().join("u.csv"), data).unwrap();
    for (field, members) in [
        (serde_json::json!(models[0]), &cli_args[..1]),
        (serde_json::json!(models), &cli_args[..]),
    ] {
        let body = serde_json::json!({"kind": "predict", "model_json": field, "data_csv": data});
        let id = server.submit(&body.to_string());
        assert_eq!(server.wait_end(id, 60)["state"], "finished");
        let job = server.get(&format!("/v1/jobs/{id}"));
        assert!(
            job["request"]["model_json"]
                .to_string()
                .contains("<inline, input-model"),
            "{job}"
        );
        let (status, served) = server.raw(
            "GET",
            &format!("/v1/jobs/{id}/files/predictions.csv"),
            &[&format!("Host: {}", server.host())],
            "",
        );
        assert_eq!(status, 200, "{served}");
        let out = cli_dir.path().join(format!("out{}", members.len()));
        let mut cli = common::psonn();
        cli.args(["predict", "--quiet", "--data"])
            .arg(cli_dir.path().join("u.csv"))
            .arg("--out")
            .arg(&out);
        for m in members {
            cli.arg("--model").arg(m);
        }
        cli.assert().success();
        let want = std::fs::read_to_string(out.join("predictions.csv")).unwrap();
        assert_eq!(served, want, "{} member(s)", members.len());
    }
    // A model that is not one, or data without its columns, is refused at submission.
    for (body, says) in [
        (
            serde_json::json!({"kind": "predict", "model_json": "[]", "data_csv": data}),
            "input-model.json",
        ),
        (
            serde_json::json!({"kind": "predict", "model_json": models[0], "data_csv": "x\n1\n"}),
            "u",
        ),
    ] {
        let (status, answer) = server.call("POST", "/v1/jobs", Some(&body.to_string()));
        assert_eq!(status, 400, "{answer}");
        assert!(answer["error"].as_str().unwrap().contains(says), "{answer}");
    }
}

#[test]
fn an_identify_job_takes_its_record_inline_and_ends_with_the_clis_choice() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let csv = common::linear_record(400, 0.0, 0.0);
    let body = serde_json::json!({
        "kind": "identify", "data_csv": csv, "inputs": "u", "outputs": "y", "grid": "linear",
        "candidate": ["ss=--model ss --lags 2,2 --hidden 3 --method lm --iterations 5"],
    });
    let id = server.submit(&body.to_string());
    assert_eq!(server.wait_end(id, 120)["state"], "finished");
    let result = server.get(&format!("/v1/jobs/{id}/result"));
    let summary = &result["summary"];
    assert_eq!(summary["parts"]["source"], "data.csv (first half)");
    let files = result["files"].as_array().unwrap();
    assert!(files.iter().any(|f| f == "model.json"), "{files:?}");
    // The CLI on the same record and flags chooses the same model.
    let cli_dir = tempfile::tempdir().unwrap();
    let data = cli_dir.path().join("data.csv");
    std::fs::write(&data, &csv).unwrap();
    let cli = common::json_of(
        common::psonn()
            .args([
                "identify",
                "--json",
                "--backend",
                "cpu",
                "--inputs",
                "u",
                "--outputs",
                "y",
            ])
            .args(["--grid", "linear", "--candidate"])
            .arg("ss=--model ss --lags 2,2 --hidden 3 --method lm --iterations 5")
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(cli_dir.path().join("out")),
    );
    assert_eq!(summary["chosen"]["name"], cli["chosen"]["name"]);
    assert_eq!(summary["chosen"]["cv"], cli["chosen"]["cv"]);
    let (status, answer) = server.call(
        "POST",
        "/v1/jobs",
        Some(r#"{"kind": "identify", "data_csv": "u,y\n1,2\n", "inputs": "u", "outputs": "y", "candidate": "x=--lags 1,1 --seed 4"}"#),
    );
    assert_eq!(status, 400, "{answer}");
    assert!(
        answer["error"]
            .as_str()
            .unwrap()
            .contains("--seed is set by identify"),
        "{answer}"
    );
}

#[test]
fn a_refused_request_names_its_data_without_the_servers_paths_and_takes_no_job_number() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let body = serde_json::json!({
        "kind": "train", "data_csv": "u,y\n1,2\n3,x\n", "inputs": "u", "outputs": "y",
        "layers": "1,4,1",
    });
    let (status, answer) = server.call("POST", "/v1/jobs", Some(&body.to_string()));
    assert_eq!(status, 400, "{answer}");
    let error = answer["error"].as_str().unwrap();
    assert!(error.starts_with("data.csv"), "{error}");
    let root = dir.path().display().to_string();
    assert!(!error.contains(&root), "{error}");
    for _ in 0..3 {
        server.call(
            "POST",
            "/v1/jobs",
            Some(r#"{"kind":"train","particles":0}"#),
        );
    }
    let id = server.submit(r#"{"kind":"train","particles":5,"iterations":5}"#);
    assert_eq!(id, 1, "refused requests took no job numbers");
    assert!(
        !dir.path().join("data/incoming/0").exists(),
        "a refused request's staging folder is removed"
    );
}

/// A named pipe in `dir`: opening it for reading blocks until a writer comes, so a server that
/// tried to read it would not answer.
fn fifo(dir: &std::path::Path) -> std::path::PathBuf {
    let path = dir.join("pipe.csv");
    let c = std::ffi::CString::new(path.display().to_string()).unwrap();
    // SAFETY: `c` is a valid NUL-terminated path for the call's duration.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0, "mkfifo");
    path
}

/// Whether some process holds the pipe open for reading (a non-blocking writer's open fails
/// with ENXIO when none does).
fn pipe_has_a_reader(path: &std::path::Path) -> bool {
    use std::os::unix::fs::OpenOptionsExt;
    std::fs::OpenOptions::new()
        .write(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
        .is_ok()
}

#[test]
fn no_file_a_client_names_is_read_by_the_service() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let pipe = fifo(dir.path());
    let link = dir.path().join("link.csv");
    std::os::unix::fs::symlink("/etc/hostname", &link).unwrap();
    let targets = [
        pipe.display().to_string(),
        "/dev/zero".into(),
        "/proc/self/environ".into(),
        "/etc/hostname".into(),
        "../../../etc/hostname".into(),
        "data/psonn.sqlite".into(),
        link.display().to_string(),
    ];
    let requests = [
        (
            r#"{"kind":"tune","plant":"press","iterations":2,"particles":3}"#,
            "profile",
        ),
        (r#"{"kind":"train","iterations":2}"#, "data"),
        (
            r#"{"kind":"train","iterations":2,"data_csv":"u,y\n1,2\n"}"#,
            "test_data",
        ),
        (r#"{"kind":"train","iterations":2}"#, "init_from"),
        (
            r#"{"kind":"sweep","particles":"10","hidden":"4"}"#,
            "dataset",
        ),
        (
            r#"{"kind":"sweep","particles":"10","hidden":"4"}"#,
            "config",
        ),
    ];
    for (base, field) in requests {
        for target in &targets {
            let mut body: Value = serde_json::from_str(base).unwrap();
            body[field] = Value::String(target.clone());
            let started = std::time::Instant::now();
            let (status, answer) = server.call("POST", "/v1/jobs", Some(&body.to_string()));
            assert_eq!(status, 400, "{body}: {answer}");
            let error = answer["error"].as_str().unwrap();
            assert!(error.starts_with(field), "{body}: {error}");
            assert!(
                !error.contains(target.as_str()),
                "the path is quoted: {error}"
            );
            assert!(
                !error.contains("No such file") && !error.contains("column"),
                "the answer tells about the file: {error}"
            );
            assert!(started.elapsed().as_secs() < 10, "{body}: slow refusal");
            assert!(!pipe_has_a_reader(&pipe), "{body}: the pipe was opened");
        }
    }
    assert_eq!(
        server.get("/v1/jobs"),
        serde_json::json!([]),
        "nothing queued"
    );
    let (status, health) = server.call("GET", "/v1/health", None);
    assert_eq!(status, 200, "the service lives on: {health}");
}

#[test]
fn a_finished_sweep_s_curve_has_a_point_for_every_cell() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let id = server.submit(
        r#"{"kind": "sweep", "particles": "10,20", "hidden": "3,4", "seeds": 1, "iterations": 30}"#,
    );
    assert_eq!(server.wait_end(id, 120)["state"], "finished");
    let curves = server.get(&format!("/v1/jobs/{id}/curves"));
    let points = curves["series"][0]["points"].as_array().unwrap();
    assert_eq!(points.len(), 4, "{curves}");
    let done: Vec<f64> = points.iter().map(|p| p[0].as_f64().unwrap()).collect();
    assert_eq!(done, [1.0, 2.0, 3.0, 4.0], "{curves}");
}

#[test]
fn a_queued_job_shows_the_steps_it_will_count() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &["--threads", "1"]);
    let running = server.submit(r#"{"kind": "train", "particles": 2000, "iterations": 1000000}"#);
    server.wait_for(running, 60, |j| j["state"] == "running");
    let train = server.submit(r#"{"kind": "train", "iterations": 777}"#);
    let sweep = server.submit(
        r#"{"kind": "sweep", "particles": "10,20", "hidden": "3,4", "seeds": 1, "iterations": 30}"#,
    );
    let scara = server.submit(
        r#"{"kind": "tune", "plant": "scara", "joint": "both", "iterations": 40, "particles": 8}"#,
    );
    for (id, total) in [(train, 777), (sweep, 4), (scara, 40)] {
        let job = server.get(&format!("/v1/jobs/{id}"));
        assert_eq!(job["state"], "queued", "{job}");
        assert_eq!(job["progress"]["done"], 0, "{job}");
        assert_eq!(job["progress"]["total"], total, "{job}");
    }
    for id in [scara, sweep, train, running] {
        server.call("DELETE", &format!("/v1/jobs/{id}"), None);
    }
}

#[test]
fn a_missing_required_field_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let (status, answer) = server.call(
        "POST",
        "/v1/jobs",
        Some(r#"{"kind": "train", "test_data_csv": "u,y\n1,2\n"}"#),
    );
    assert_eq!(status, 400, "{answer}");
    assert_eq!(
        answer["error"],
        "the following required arguments were not provided: --data <FILE>"
    );
}

#[test]
fn a_start_model_that_cannot_start_the_job_is_refused_at_submission() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let narx = serde_json::json!({
        "kind": "train", "lags": "1,1", "layers": "2,3,1", "inputs": "u", "outputs": "y",
        "iterations": 20, "particles": 10, "fit": "simulation", "split": "halves",
        "data_csv": linear_record(200, 0.0, 0.0),
    });
    let mut one_step = narx.clone();
    one_step["fit"] = "one-step".into();
    let first = server.submit(&one_step.to_string());
    assert_eq!(server.wait_end(first, 120)["state"], "finished");
    let model = server.get(&format!("/v1/jobs/{first}/result"))["model"].clone();
    let mut wider = model.clone();
    wider["layers"] = serde_json::json!([2, 4, 1]);
    let mut nan = model.clone();
    nan["weights"][0] = serde_json::json!("NaN");
    let mut more = model.clone();
    more["weights"]
        .as_array_mut()
        .unwrap()
        .extend((0..100_000).map(|_| serde_json::json!(0.5)));
    let mut other_range = model.clone();
    other_range["inputs"][0]["range"]["max"] = serde_json::json!(1e6);
    for (start, says) in [
        ("[]".to_string(), "not a psonn model"),
        (model.to_string()[..40].to_string(), "not a psonn model"),
        (more.to_string(), "weights for a"),
        (nan.to_string(), "not a psonn model"),
        (wider.to_string(), "weights for a"),
        (other_range.to_string(), "its inputs"),
    ] {
        let mut warm = narx.clone();
        warm["init_from_json"] = Value::String(start);
        let (status, answer) = server.call("POST", "/v1/jobs", Some(&warm.to_string()));
        assert_eq!(status, 400, "{says}: {answer}");
        let error = answer["error"].as_str().unwrap();
        assert!(error.contains(says), "{says}: {error}");
        assert!(
            !error.contains(&dir.path().display().to_string()),
            "{error}"
        );
    }
    assert_eq!(
        server.get("/v1/jobs").as_array().unwrap().len(),
        1,
        "nothing more queued"
    );
}

#[test]
fn a_narx_simulation_fit_takes_its_test_record_and_start_model_inline() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let narx = serde_json::json!({
        "kind": "train", "lags": "1,1", "layers": "2,3,1", "inputs": "u", "outputs": "y",
        "iterations": 20, "particles": 10,
        "data_csv": linear_record(200, 0.0, 0.0), "test_data_csv": linear_record(120, 2.0, 1.3),
    });
    let first = server.submit(&narx.to_string());
    assert_eq!(server.wait_end(first, 120)["state"], "finished");
    let result = server.get(&format!("/v1/jobs/{first}/result"));
    assert_eq!(
        result["summary"]["test"]["samples"], 119,
        "every row of the test record tests"
    );
    let mut warm = narx.clone();
    warm["fit"] = "simulation".into();
    warm["init_from_json"] = Value::String(result["model"].to_string());
    let second = server.submit(&warm.to_string());
    let job = server.wait_end(second, 120);
    assert_eq!(job["state"], "finished", "{job}");
    assert_eq!(job["request"]["init_from_json"], "<inline, init-from.json>");
    assert_eq!(job["request"]["test_data_csv"], "<inline, test-data.csv>");
    let root = dir.path().display().to_string();
    let summary = server.get(&format!("/v1/jobs/{second}/result"))["summary"].to_string();
    assert!(
        !summary.contains(&root),
        "the server's folders stay private: {summary}"
    );
    // The CLI on the same files gives the same model.
    let files = dir.path().join("cli");
    std::fs::create_dir(&files).unwrap();
    for (name, text) in [
        ("train.csv", narx["data_csv"].as_str().unwrap().to_string()),
        (
            "test.csv",
            narx["test_data_csv"].as_str().unwrap().to_string(),
        ),
        ("start.json", result["model"].to_string()),
    ] {
        std::fs::write(files.join(name), text).unwrap();
    }
    let path = |n: &str| files.join(n).display().to_string();
    let cli = cli_weights(&[
        "--lags",
        "1,1",
        "--layers",
        "2,3,1",
        "--inputs",
        "u",
        "--outputs",
        "y",
        "--iterations",
        "20",
        "--particles",
        "10",
        "--fit",
        "simulation",
        "--data",
        &path("train.csv"),
        "--test-data",
        &path("test.csv"),
        "--init-from",
        &path("start.json"),
    ]);
    let service = weights(&server.get(&format!("/v1/jobs/{second}/result")));
    assert_eq!(service, cli);
}

#[test]
fn a_press_tune_takes_its_ram_profile_inline_and_refuses_a_bad_one_by_line() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let profile = "t,x\n0,0\n1,170\n2.5,200\n2.7,200\n4,0\n";
    let body = serde_json::json!({"kind": "tune", "plant": "press", "iterations": 2,
        "particles": 3, "profile_csv": profile});
    let id = server.submit(&body.to_string());
    assert_eq!(server.wait_end(id, 120)["state"], "finished");
    let bad = serde_json::json!({"kind": "tune", "plant": "press", "iterations": 2,
        "particles": 3, "profile_csv": "t,x\n0,0\n0,10\n"});
    let (status, answer) = server.call("POST", "/v1/jobs", Some(&bad.to_string()));
    assert_eq!(status, 400, "{answer}");
    let error = answer["error"].as_str().unwrap();
    assert!(error.starts_with("profile.csv:3"), "{error}");
    let both = serde_json::json!({"kind": "tune", "plant": "press", "profile": "ram",
        "profile_csv": profile});
    let (status, answer) = server.call("POST", "/v1/jobs", Some(&both.to_string()));
    assert_eq!(status, 400, "{answer}");
}

#[test]
fn one_stream_follows_many_jobs_each_event_naming_its_job() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let ids: Vec<i64> = (1..=3)
        .map(|seed| {
            server.submit(&format!(
                r#"{{"kind":"train","iterations":200,"particles":8,"seed":{seed}}}"#
            ))
        })
        .collect();
    let events = server.stream(&format!("/v1/events?jobs={},{},{}", ids[0], ids[1], ids[2]));
    for id in &ids {
        let of_job: Vec<&(String, Value)> =
            events.iter().filter(|(_, d)| d["job"] == *id).collect();
        assert_eq!(of_job[0].0, "state", "job {id} opens with its state");
        let (last, data) = of_job.last().unwrap();
        assert_eq!(
            (last.as_str(), data["state"].as_str()),
            ("state", Some("finished"))
        );
    }
    assert!(events.iter().all(|(_, d)| d["job"].is_i64()), "{events:?}");
    let (status, answer) = server.call("GET", "/v1/events?jobs=1,x", None);
    assert_eq!(status, 400, "{answer}");
    let (status, _) = server.call("GET", "/v1/events?jobs=99", None);
    assert_eq!(status, 404);
}

#[test]
fn every_route_refuses_a_query_parameter_it_does_not_take_or_one_given_twice() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let id = server.submit(r#"{"kind":"train","iterations":5,"particles":4}"#);
    server.wait_end(id, 60);
    for (path, says) in [
        (
            "/v1/health?verbose=1".to_string(),
            "unknown query parameter 'verbose' (this route takes none)",
        ),
        (
            format!("/v1/jobs/{id}/result?x=1"),
            "unknown query parameter 'x'",
        ),
        (
            format!("/v1/jobs/{id}/curves?since=3"),
            "unknown query parameter 'since'",
        ),
        (
            format!("/v1/jobs/{id}/events?jobs=1"),
            "unknown query parameter 'jobs'",
        ),
        (
            "/v1/events?jobs=1&limit=2".to_string(),
            "(this route takes jobs)",
        ),
        (
            "/v1/health?token=a&token=a".to_string(),
            "'token' given more than once",
        ),
        ("/?page=2".to_string(), "unknown query parameter 'page'"),
    ] {
        let (status, body) = server.raw("GET", &path, &[&format!("Host: {}", server.host())], "");
        assert_eq!(status, 400, "{path}: {body}");
        assert!(body.contains(says), "{path}: {body}");
    }
    let (status, _) = server.raw(
        "GET",
        "/favicon.ico",
        &[&format!("Host: {}", server.host())],
        "",
    );
    assert_eq!(
        status, 204,
        "the page's icon: an empty answer, no 404 in the console"
    );
    // What the routes take still passes.
    let (status, _) = server.call("GET", "/v1/jobs?state=finished&limit=5", None);
    assert_eq!(status, 200);
}

#[test]
fn two_host_headers_and_an_absolute_form_target_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let host = format!("Host: {}", server.host());
    let (status, body) = server.raw("GET", "/v1/jobs", &[&host, "Host: 127.0.0.1:1"], "");
    assert_eq!(status, 400, "{body}");
    assert!(body.contains("more than one Host header"), "{body}");
    let (status, body) = server.raw("GET", "http://evil.example/v1/jobs", &[&host], "");
    assert_eq!(status, 400, "{body}");
    assert!(body.contains("absolute-form"), "{body}");
    let (status, _) = server.raw("GET", "/v1/jobs", &[&host], "");
    assert_eq!(status, 200);
}

#[test]
fn a_query_parameter_given_twice_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    for path in ["/v1/jobs?kind=train&kind=sweep", "/v1/events?jobs=1&jobs=2"] {
        let (status, answer) = server.call("GET", path, None);
        assert_eq!(status, 400, "{path}: {answer}");
        assert!(
            answer["error"].as_str().unwrap().contains("more than once"),
            "{answer}"
        );
    }
    let id = server.submit(r#"{"kind":"train","iterations":5,"particles":4}"#);
    server.wait_end(id, 60);
    let (status, _) = server.call(
        "DELETE",
        &format!("/v1/jobs/{id}?purge=true&purge=false"),
        None,
    );
    assert_eq!(status, 400);
}

#[test]
fn a_running_job_is_cancelled_and_then_refuses_a_second_cancel() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let id = server.submit(r#"{"kind": "train", "particles": 2000, "iterations": 100000}"#);
    let queued = server.submit(r#"{"kind": "train", "iterations": 100}"#);
    server.wait_for(id, 60, |j| j["progress"]["done"].as_u64() > Some(0));
    let (status, body) = server.call("DELETE", &format!("/v1/jobs/{queued}"), None);
    assert_eq!((status, body["state"].as_str()), (200, Some("cancelled")));
    let (status, _) = server.call("DELETE", &format!("/v1/jobs/{id}"), None);
    assert_eq!(status, 202);
    assert_eq!(server.wait_end(id, 60)["state"], "cancelled");
    let (status, body) = server.call("DELETE", &format!("/v1/jobs/{id}"), None);
    assert_eq!(status, 409, "{body}");
    assert!(body["error"]
        .as_str()
        .unwrap()
        .contains("already cancelled"));
    let (status, _) = server.call("GET", &format!("/v1/jobs/{id}/result"), None);
    assert_eq!(status, 409);
}

#[test]
fn a_job_killed_with_the_server_resumes_and_ends_with_the_uninterrupted_result() {
    let dir = tempfile::tempdir().unwrap();
    let body = r#"{"kind": "train", "particles": 600, "iterations": 3000, "seed": 4}"#;
    let server = Server::start(dir.path(), &[]);
    let id = server.submit(body);
    let queued = server.submit(r#"{"kind": "train", "iterations": 50, "seed": 2}"#);
    server.wait_for(id, 120, |j| j["progress"]["done"].as_u64() >= Some(400));
    let checkpoint = dir.path().join(format!("jobs/{id}/checkpoint.bin"));
    assert!(checkpoint.exists(), "a checkpoint by iteration 400");
    server.kill();

    let server = Server::start(dir.path(), &[]);
    let job = server.wait_end(id, 300);
    assert_eq!(job["state"], "finished", "{job}");
    assert_eq!(server.wait_end(queued, 60)["state"], "finished");
    let result = server.get(&format!("/v1/jobs/{id}/result"));
    let expected = cli_weights(&["--particles", "600", "--iterations", "3000", "--seed", "4"]);
    assert_eq!(weights(&result), expected);
    // The resume point is the service's own, not one of the job's results.
    let files = result["files"].as_array().unwrap();
    assert!(!files.iter().any(|f| f == "checkpoint.bin"), "{files:?}");
}

#[test]
fn a_shutdown_requeues_the_running_job_which_resumes_at_the_next_start() {
    let dir = tempfile::tempdir().unwrap();
    let body = r#"{"kind": "train", "particles": 500, "iterations": 2500, "seed": 6, "checkpoint_every": 250}"#;
    let server = Server::start(dir.path(), &[]);
    let id = server.submit(body);
    server.wait_for(id, 120, |j| j["progress"]["done"].as_u64() >= Some(300));
    let url = server.url.clone();
    let listener = std::thread::spawn(move || serve::events(&url, id));
    std::thread::sleep(std::time::Duration::from_millis(200));
    assert_eq!(server.terminate(), Some(0), "a clean exit");
    let events = listener.join().unwrap();
    assert_eq!(
        events
            .last()
            .map(|(e, d)| (e.as_str(), d["state"].as_str())),
        Some(("state", Some("queued"))),
        "the stream ends with the job back in the queue: {events:?}"
    );

    let server = Server::start(dir.path(), &[]);
    assert_eq!(server.wait_end(id, 300)["state"], "finished");
    let result = server.get(&format!("/v1/jobs/{id}/result"));
    let expected = cli_weights(&["--particles", "500", "--iterations", "2500", "--seed", "6"]);
    assert_eq!(weights(&result), expected);
}

/// Each bad request: its body, the status and words of the answer.
#[test]
fn bad_requests_are_refused_with_the_cli_message_and_status() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &["--max-body", "4096", "--max-size", "1000000"]);
    let cases: &[(&str, u16, &str)] = &[
        (r#"{"kind": "train""#, 400, "malformed JSON"),
        (r#"[1, 2]"#, 400, "JSON object"),
        (r#"{"particles": 3}"#, 400, "needs \"kind\""),
        (r#"{"kind": "bake"}"#, 400, "kind: expected one of"),
        (
            r#"{"kind": "train", "particlez": 3}"#,
            400,
            "unknown field 'particlez'",
        ),
        (
            r#"{"kind": "train", "particles": 0}"#,
            400,
            "\"particles\": must be 1 to",
        ),
        (r#"{"kind": "train", "layers": "2,20,3"}"#, 400, "layers"),
        (
            r#"{"kind": "train", "particles": "many"}"#,
            400,
            "invalid value 'many'",
        ),
        (
            r#"{"kind": "train", "out": "/tmp/x"}"#,
            400,
            "out: not accepted here",
        ),
        (
            r#"{"kind": "train", "data": "/etc/passwd"}"#,
            400,
            "data_csv",
        ),
        (
            r#"{"kind": "sweep", "particles": "10", "hidden": "4", "dataset": "/etc/passwd"}"#,
            400,
            "arbitrary, circle",
        ),
        (r#"{"kind": "tune", "iterations": 5}"#, 400, "plant"),
        (
            r#"{"kind": "train", "gain": {"a": 1}}"#,
            400,
            "expected a string",
        ),
        (
            r#"{"kind": "train", "particles": 100000}"#,
            413,
            "--max-size",
        ),
    ];
    for (body, status, words) in cases {
        let (got, answer) = server.call("POST", "/v1/jobs", Some(body));
        let message = answer["error"].as_str().unwrap_or_default();
        assert_eq!(got, *status, "{body}: {answer}");
        assert!(
            message.contains(words),
            "{body}: expected '{words}' in '{message}'"
        );
    }
    let big = format!(
        r#"{{"kind": "train", "seed": 1, "x": "{}"}}"#,
        "a".repeat(5000)
    );
    let (status, answer) = server.call("POST", "/v1/jobs", Some(&big));
    assert_eq!(status, 413, "{answer}");
    assert!(answer["error"].as_str().unwrap().contains("--max-body"));
    assert_eq!(
        server.get("/v1/jobs"),
        serde_json::json!([]),
        "nothing queued"
    );
}

#[test]
fn the_cli_and_the_service_refuse_a_bad_value_with_one_reason_each_in_its_own_words() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let o = psonn().args(["train", "--c1", "9"]).output().unwrap();
    let cli = String::from_utf8_lossy(&o.stderr);
    let (status, answer) = server.call("POST", "/v1/jobs", Some(r#"{"kind": "train", "c1": 9}"#));
    assert_eq!(status, 400);
    let message = answer["error"].as_str().unwrap();
    // The setting as each edge's user wrote it: a flag, a JSON field.
    let reason = message.strip_prefix("\"c1\": ").expect(message);
    assert_eq!(cli.trim(), format!("psonn: --c1: {reason}"));
    let (_, answer) = server.call(
        "POST",
        "/v1/jobs",
        Some(r#"{"kind": "train", "velocity": "comprehensive", "c2": 1}"#),
    );
    let message = answer["error"].as_str().unwrap();
    assert!(
        message.starts_with("\"c2\": ") && message.contains("leave \"c2\" out"),
        "{message}"
    );
    assert!(!message.contains("--"), "{message}");
}

#[test]
fn unknown_jobs_routes_and_files_are_404() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let id = server.submit(r#"{"kind": "train", "iterations": 20}"#);
    server.wait_end(id, 60);
    for path in [
        "/v1/jobs/999".to_string(),
        "/v1/nothing".to_string(),
        format!("/v1/jobs/{id}/files/..%2Fpsonn.sqlite"),
        format!("/v1/jobs/{id}/files/%2Fetc%2Fpasswd"),
        format!("/v1/jobs/{id}/files/absent.svg"),
    ] {
        let (status, answer) = server.call("GET", &path, None);
        assert_eq!(status, 404, "{path}: {answer}");
        assert!(answer["error"].is_string(), "{path}: {answer}");
    }
    let (status, model) = server.call("GET", &format!("/v1/jobs/{id}/files/model.json"), None);
    assert_eq!(status, 200);
    assert_eq!(model["format"], "psonn-model/1");
    let (status, svg) = server.call("GET", &format!("/v1/jobs/{id}/convergence.svg"), None);
    assert_eq!(status, 200);
    assert!(svg.as_str().unwrap().starts_with("<svg"));
}

#[test]
fn a_token_is_required_when_one_is_configured() {
    let dir = tempfile::tempdir().unwrap();
    let mut server =
        Server::start_with_token(&dir.path().join("data"), "correct-horse-battery-staple");
    assert_eq!(server.call("GET", "/v1/health", None).0, 200);
    server.token = Some("wrong-horse-battery-staple!".into());
    let (status, answer) = server.call("GET", "/v1/jobs", None);
    assert_eq!(
        (status, answer["error"].as_str()),
        (401, Some("wrong token"))
    );
    server.token = None;
    let (status, answer) = server.call("POST", "/v1/jobs", Some(r#"{"kind": "train"}"#));
    assert_eq!(status, 401, "{answer}");
    assert!(answer["error"].as_str().unwrap().contains("bearer token"));
}

#[test]
fn without_a_token_a_request_addressed_to_another_host_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let (status, body) = server.raw("GET", "/v1/jobs", &["Host: attacker.example"], "");
    assert_eq!(status, 403, "{body}");
    assert!(
        body.contains("Host 'attacker.example' is not a loopback name"),
        "{body}"
    );
    let own = format!("Host: {}", server.host());
    assert_eq!(server.raw("GET", "/v1/jobs", &[&own], "").0, 200);
    assert_eq!(
        server.raw("GET", "/v1/health", &["Host: localhost"], "").0,
        200
    );
}

#[test]
fn without_a_token_a_submission_from_another_site_is_refused_and_queues_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let own = format!("Host: {}", server.host());
    let job = r#"{"kind":"train","particles":5,"iterations":5}"#;
    let (status, body) = server.raw(
        "POST",
        "/v1/jobs",
        &[
            &own,
            "Origin: http://evil.example",
            "Content-Type: text/plain",
        ],
        job,
    );
    assert_eq!(status, 403, "{body}");
    assert!(
        body.contains("Origin 'http://evil.example' is not this service's own"),
        "{body}"
    );
    assert_eq!(server.get("/v1/jobs").as_array().map(Vec::len), Some(0));
    // The service's own page, same origin, may submit.
    let same = format!("Origin: http://{}", server.host());
    let (status, body) = server.raw("POST", "/v1/jobs", &[&own, &same], job);
    assert_eq!(status, 201, "{body}");
}

#[test]
fn a_token_is_taken_in_a_query_only_on_event_streams_and_the_scheme_in_any_case() {
    let dir = tempfile::tempdir().unwrap();
    let token = "correct-horse-battery-staple";
    let server = Server::start_with_token(&dir.path().join("data"), token);
    let own = format!("Host: {}", server.host());
    let (status, _) = server.raw("GET", &format!("/v1/jobs?token={token}"), &[&own], "");
    assert_eq!(status, 401);
    // Past the token check, an event stream of no job is not found.
    let (status, _) = server.raw(
        "GET",
        &format!("/v1/jobs/99/events?token={token}"),
        &[&own],
        "",
    );
    assert_eq!(status, 404);
    let lower = format!("Authorization: bearer {token}");
    assert_eq!(server.raw("GET", "/v1/jobs", &[&own, &lower], "").0, 200);
    // Health answers a monitor without credentials.
    assert_eq!(server.raw("GET", "/v1/health", &[&own], "").0, 200);
}

#[test]
fn every_reply_carries_the_security_headers_and_the_page_its_policy() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let get = |path: &str| ureq::get(&format!("{}{path}", server.url)).call().unwrap();
    for path in ["/", "/v1/health", "/v1/jobs"] {
        let r = get(path);
        assert_eq!(
            r.header("x-content-type-options"),
            Some("nosniff"),
            "{path}"
        );
        assert_eq!(r.header("referrer-policy"), Some("no-referrer"), "{path}");
    }
    let csp = get("/")
        .header("content-security-policy")
        .map(str::to_string);
    assert!(
        csp.as_deref()
            .is_some_and(|c| c.contains("frame-ancestors 'none'")),
        "{csp:?}"
    );
}

#[test]
fn a_sweep_of_a_billion_cells_is_refused_by_its_numbers_and_the_server_lives_on() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let sizes: Vec<String> = (1..=1000).map(|n| n.to_string()).collect();
    let sizes = sizes.join(",");
    let body = format!(
        r#"{{"kind":"sweep","particles":[{sizes}],"hidden":[{sizes}],"seeds":1000,"iterations":10}}"#
    );
    assert!(body.len() < 10_000);
    let (status, answer) = server.call("POST", "/v1/jobs", Some(&body));
    assert_eq!(status, 413, "{answer}");
    let error = answer["error"].as_str().unwrap();
    assert!(
        error.contains("1000000000 cells") && error.contains("--max-cells"),
        "{error}"
    );
    assert_eq!(server.call("GET", "/v1/health", None).0, 200);
    // Within the cell count, the whole sweep's work is bounded too.
    let (status, answer) = server.call(
        "POST",
        "/v1/jobs",
        Some(r#"{"kind":"sweep","particles":[100000],"hidden":[1000],"seeds":1000,"iterations":1000000}"#),
    );
    assert_eq!(status, 413, "{answer}");
    assert!(
        answer["error"]
            .as_str()
            .unwrap()
            .contains("over all its runs"),
        "{answer}"
    );
    assert_eq!(server.get("/v1/jobs").as_array().map(Vec::len), Some(0));
}

#[test]
fn every_error_is_json_with_its_code_the_frameworks_rejections_included() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    for (method, path, status) in [
        ("GET", "/v1/jobs/abc", 400),
        ("PUT", "/v1/jobs", 405),
        ("GET", "/v1/nothing", 404),
    ] {
        let (got, answer) = server.call(method, path, None);
        assert_eq!(got, status, "{method} {path}: {answer}");
        assert_eq!(answer["code"], status, "{method} {path}: {answer}");
        let error = answer["error"].as_str().unwrap_or_default();
        assert!(
            !error.is_empty() && error.len() <= 210,
            "{method} {path}: {answer}"
        );
    }
}

#[test]
fn an_error_about_a_huge_input_quotes_only_an_excerpt_of_it() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let name = "x".repeat(100_000);
    let body = format!(r#"{{"kind":"train","{name}":1}}"#);
    let (status, answer) = server.call("POST", "/v1/jobs", Some(&body));
    assert_eq!(status, 400, "{}", &answer.to_string()[..200]);
    let error = answer["error"].as_str().unwrap();
    assert!(error.chars().count() <= 501, "{} characters", error.len());
    // The name cut short, the known fields still listed.
    assert!(
        error.contains("…' for a train job (fields: out,"),
        "{}",
        &error[..200]
    );
}

#[test]
fn a_submission_past_the_queue_limit_is_refused_and_the_queue_keeps_its_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &["--max-queued", "1"]);
    let long = r#"{"kind": "train", "iterations": 1000000}"#;
    let running = server.submit(long);
    server.wait_for(running, 60, |j| j["state"] == "running");
    let waiting = server.submit(long);
    let (status, answer) = server.call("POST", "/v1/jobs", Some(long));
    assert_eq!(status, 413, "{answer}");
    assert!(
        answer["error"].as_str().unwrap().contains("--max-queued"),
        "{answer}"
    );
    let states: Vec<Value> = server
        .get("/v1/jobs")
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["state"].clone())
        .collect();
    assert_eq!(states, ["running", "queued"]);
    for id in [waiting, running] {
        server.call("DELETE", &format!("/v1/jobs/{id}"), None);
    }
}

#[test]
fn more_slow_sockets_than_the_connection_cap_leave_health_and_the_page_answering_at_once() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let addr = server.host();
    // Past the cap of 512, each holding its slot for the whole 10 s header deadline.
    let _slow: Vec<std::net::TcpStream> = (0..600)
        .map(|k| {
            let mut c = std::net::TcpStream::connect(&addr).unwrap();
            if k % 2 == 0 {
                c.write_all(b"GET / HTTP/1.1\r\n").unwrap();
            }
            c
        })
        .collect();
    std::thread::sleep(std::time::Duration::from_millis(300));
    for path in ["/v1/health", "/"] {
        let start = std::time::Instant::now();
        let (status, _) = server.raw("GET", path, &[&format!("Host: {addr}")], "");
        assert_eq!(status, 200, "{path}");
        let took = start.elapsed();
        assert!(took < std::time::Duration::from_secs(1), "{path}: {took:?}");
    }
}

#[test]
fn slow_clients_are_dropped_at_the_header_deadline_and_others_are_served_meanwhile() {
    use std::io::{Read, Write};
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &["--header-timeout", "1"]);
    let addr = server.host();
    // Half a request line, and a connection that sends nothing at all.
    let mut slow: Vec<std::net::TcpStream> = (0..100)
        .map(|k| {
            let mut c = std::net::TcpStream::connect(&addr).unwrap();
            if k % 2 == 0 {
                c.write_all(b"GET / HTTP/1.1\r\n").unwrap();
            }
            c
        })
        .collect();
    let start = std::time::Instant::now();
    assert_eq!(server.call("GET", "/v1/health", None).0, 200);
    assert!(start.elapsed() < std::time::Duration::from_millis(900));
    for c in &mut slow {
        c.set_read_timeout(Some(std::time::Duration::from_secs(10)))
            .unwrap();
        let mut buf = Vec::new();
        // Closed by the server (an error reply, or none), not left open.
        let read = c.read_to_end(&mut buf);
        assert!(read.is_ok(), "still open after 10 s: {read:?}");
    }
    assert!(start.elapsed() < std::time::Duration::from_secs(5));
}

#[test]
fn listings_come_in_pages_and_filters_and_an_ended_job_can_be_purged() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let server = Server::start(&data, &[]);
    let ids: Vec<i64> = (0..3)
        .map(|_| server.submit(r#"{"kind": "train", "iterations": 20}"#))
        .collect();
    for &id in &ids {
        server.wait_end(id, 120);
    }
    let list = |query: &str| -> Vec<i64> {
        server
            .get(&format!("/v1/jobs{query}"))
            .as_array()
            .unwrap()
            .iter()
            .map(|j| j["id"].as_i64().unwrap())
            .collect()
    };
    assert_eq!(list(""), ids);
    assert_eq!(list("?limit=2"), ids[..2]);
    assert_eq!(list(&format!("?limit=2&after={}", ids[1])), ids[2..]);
    assert_eq!(list("?state=finished&kind=train"), ids);
    assert!(list("?state=running").is_empty());
    for bad in ["?limit=0", "?limit=5000", "?state=sleeping", "?colour=red"] {
        let (status, answer) = server.call("GET", &format!("/v1/jobs{bad}"), None);
        assert_eq!(status, 400, "{bad}: {answer}");
    }
    let folder = data.join("jobs").join(ids[0].to_string());
    assert!(folder.exists());
    let (status, answer) = server.call("DELETE", &format!("/v1/jobs/{}?purge=true", ids[0]), None);
    assert_eq!(
        (status, &answer["purged"]),
        (200, &Value::Bool(true)),
        "{answer}"
    );
    assert!(!folder.exists());
    assert_eq!(list(""), ids[1..]);
    assert_eq!(
        server.call("GET", &format!("/v1/jobs/{}", ids[0]), None).0,
        404
    );
    // A running job is not purged.
    let running = server.submit(r#"{"kind": "train", "iterations": 1000000}"#);
    server.wait_for(running, 60, |j| j["state"] == "running");
    let (status, _) = server.call("DELETE", &format!("/v1/jobs/{running}?purge=true"), None);
    assert_eq!(status, 409);
    server.call("DELETE", &format!("/v1/jobs/{running}"), None);
}

#[test]
fn a_result_carries_the_summary_and_model_as_written_every_number_intact() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let server = Server::start(&data, &[]);
    let id = server.submit(r#"{"kind": "train", "iterations": 30, "inertia": "0.9:0.4"}"#);
    server.wait_end(id, 120);
    let folder = data.join("jobs").join(id.to_string());
    let summary = std::fs::read_to_string(folder.join("summary.json")).unwrap();
    let model = std::fs::read_to_string(folder.join("model.json")).unwrap();
    let own = format!("Host: {}", server.host());
    let (status, body) = server.raw("GET", &format!("/v1/jobs/{id}/result"), &[&own], "");
    assert_eq!(status, 200, "{body}");
    assert!(
        body.contains(summary.trim()),
        "the summary's text is not in the result"
    );
    assert!(
        body.contains(model.trim()),
        "the model's text is not in the result"
    );
    assert!(summary.contains("\"start\": 0.9,"), "{summary}");
}

#[test]
fn metrics_count_jobs_by_state_in_the_prometheus_format() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let id = server.submit(r#"{"kind": "train", "iterations": 20}"#);
    server.wait_end(id, 120);
    let reply = ureq::get(&format!("{}/v1/metrics", server.url))
        .call()
        .unwrap();
    assert!(reply.content_type().starts_with("text/plain"));
    let text = reply.into_string().unwrap();
    for line in [
        "psonn_jobs{state=\"finished\"} 1",
        "psonn_jobs{state=\"queued\"} 0",
        "psonn_job_run_seconds_count 1",
        "psonn_workers 1",
    ] {
        assert!(text.lines().any(|l| l == line), "no '{line}' in:\n{text}");
    }
    assert!(text.contains("psonn_backend_info{kind=\"cpu\""), "{text}");
}

#[test]
fn every_request_is_logged_on_stderr_without_its_token() {
    let dir = tempfile::tempdir().unwrap();
    let token = "correct-horse-battery-staple";
    let file = dir.path().join("token");
    std::fs::write(&file, token).unwrap();
    let server = Server::spawn(
        &dir.path().join("data"),
        "cpu",
        &["--token-file", file.to_str().unwrap()],
        std::process::Stdio::piped(),
    )
    .unwrap();
    let own = format!("Host: {}", server.host());
    server.raw(
        "GET",
        &format!("/v1/jobs/7/events?token={token}"),
        &[&own],
        "",
    );
    server.raw("GET", "/v1/health", &[&own], "");
    let log = server.kill_and_read_stderr();
    assert!(log.contains("GET /v1/jobs/7/events 404"), "{log}");
    assert!(log.contains("GET /v1/health 200"), "{log}");
    assert!(!log.contains(token), "{log}");
}

#[test]
fn a_host_name_of_this_machine_is_a_listen_address() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::spawn(
        &dir.path().join("data"),
        "cpu",
        &["--quiet", "--listen", "localhost:0"],
        std::process::Stdio::inherit(),
    )
    .unwrap();
    assert!(
        server.url.starts_with("http://127.0.0.1:"),
        "{}",
        server.url
    );
    assert_eq!(server.call("GET", "/v1/health", None).0, 200);
}

#[test]
fn keep_finished_removes_the_older_ended_jobs_and_their_folders() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let server = Server::start(&data, &["--keep-finished", "1"]);
    let ids: Vec<i64> = (0..3)
        .map(|_| {
            let id = server.submit(r#"{"kind": "train", "iterations": 10}"#);
            server.wait_end(id, 120);
            id
        })
        .collect();
    // Retention runs after each job has been recorded: wait for the last pass.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    let listed = loop {
        let listed: Vec<i64> = server
            .get("/v1/jobs")
            .as_array()
            .unwrap()
            .iter()
            .map(|j| j["id"].as_i64().unwrap())
            .collect();
        if listed.len() == 1 || std::time::Instant::now() > deadline {
            break listed;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    assert_eq!(listed, [ids[2]]);
    for &gone in &ids[..2] {
        assert!(
            !data.join("jobs").join(gone.to_string()).exists(),
            "job {gone}"
        );
    }
    assert!(data.join("jobs").join(ids[2].to_string()).exists());
}

/// Whether `value` conforms to `schema` of the OpenAPI document `doc` (the subset of JSON Schema
/// its generator emits: `type` or a list of types, `required`, `properties`, `items`, `enum`,
/// `$ref`, `oneOf`); the first mismatch, with its path.
fn conforms(value: &Value, schema: &Value, doc: &Value, at: &str) -> Result<(), String> {
    if let Some(r) = schema["$ref"].as_str() {
        let name = r.trim_start_matches("#/components/schemas/");
        return conforms(value, &doc["components"]["schemas"][name], doc, at);
    }
    if let Some(options) = schema["oneOf"].as_array() {
        return options
            .iter()
            .any(|o| conforms(value, o, doc, at).is_ok())
            .then_some(())
            .ok_or(format!("{at}: {value} matches none of {schema}"));
    }
    let kind = match value {
        Value::Null => "null",
        Value::Bool(_) => "boolean",
        Value::Number(n) if n.is_i64() || n.is_u64() => "integer",
        Value::Number(_) => "number",
        Value::String(_) => "string",
        Value::Array(_) => "array",
        Value::Object(_) => "object",
    };
    let allowed: Vec<&str> = match &schema["type"] {
        Value::String(t) => vec![t.as_str()],
        Value::Array(ts) => ts.iter().filter_map(Value::as_str).collect(),
        _ => vec![],
    };
    let fits = |t: &&str| *t == kind || (*t == "number" && kind == "integer");
    if !allowed.is_empty() && !allowed.iter().any(fits) {
        return Err(format!("{at}: {kind} where the schema says {allowed:?}"));
    }
    if let Some(options) = schema["enum"].as_array() {
        if !options.contains(value) {
            return Err(format!("{at}: {value} is not one of {options:?}"));
        }
    }
    if let (Value::Object(map), Some(props)) = (value, schema["properties"].as_object()) {
        for name in schema["required"].as_array().into_iter().flatten() {
            let name = name.as_str().unwrap_or_default();
            if !map.contains_key(name) {
                return Err(format!("{at}: '{name}' missing"));
            }
        }
        for (name, v) in map {
            let Some(p) = props.get(name) else {
                return Err(format!("{at}: '{name}' is not in the schema"));
            };
            conforms(v, p, doc, &format!("{at}.{name}"))?;
        }
    }
    if let (Value::Array(items), Some(item)) = (value, schema.get("items")) {
        for (k, v) in items.iter().enumerate() {
            conforms(v, item, doc, &format!("{at}[{k}]"))?;
        }
    }
    Ok(())
}

#[test]
fn the_openapi_document_lists_every_route_and_real_replies_conform_to_it() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let doc = server.get("/v1/openapi.json");
    assert!(
        doc["openapi"].as_str().unwrap().starts_with("3."),
        "{}",
        doc["openapi"]
    );
    let paths = doc["paths"].as_object().unwrap();
    for route in [
        "/v1/jobs",
        "/v1/jobs/{id}",
        "/v1/jobs/{id}/events",
        "/v1/jobs/{id}/result",
        "/v1/jobs/{id}/files/{name}",
        "/v1/jobs/{id}/convergence.svg",
        "/v1/jobs/{id}/curves",
        "/v1/events",
        "/v1/health",
        "/v1/metrics",
        "/v1/openapi.json",
    ] {
        assert!(paths.contains_key(route), "{route} is not documented");
    }
    // A job's files are served with their own types, and the document says which.
    let file_types = doc["paths"]["/v1/jobs/{id}/files/{name}"]["get"]["responses"]["200"]
        ["content"]
        .as_object()
        .unwrap();
    for kind in ["application/json", "text/csv", "image/svg+xml", "image/png"] {
        assert!(file_types.contains_key(kind), "{kind}: {file_types:?}");
    }
    let schema = |path: &str, method: &str, status: &str| {
        doc["paths"][path][method]["responses"][status]["content"]["application/json"]["schema"]
            .clone()
    };
    let check = |value: &Value, schema: Value, what: &str| {
        assert!(schema.is_object(), "{what}: no schema");
        if let Err(e) = conforms(value, &schema, &doc, what) {
            panic!("{e}\n{value}");
        }
    };
    let (status, created) = server.call(
        "POST",
        "/v1/jobs",
        Some(r#"{"kind": "train", "iterations": 10}"#),
    );
    assert_eq!(status, 201);
    check(&created, schema("/v1/jobs", "post", "201"), "POST /v1/jobs");
    let id = created["id"].as_i64().unwrap();
    let ended = server.wait_end(id, 120);
    check(
        &ended,
        schema("/v1/jobs/{id}", "get", "200"),
        "GET /v1/jobs/{id}",
    );
    check(
        &server.get("/v1/jobs"),
        schema("/v1/jobs", "get", "200"),
        "GET /v1/jobs",
    );
    check(
        &server.get("/v1/health"),
        schema("/v1/health", "get", "200"),
        "GET /v1/health",
    );
    let result = server.get(&format!("/v1/jobs/{id}/result"));
    check(
        &result,
        schema("/v1/jobs/{id}/result", "get", "200"),
        "GET /v1/jobs/{id}/result",
    );
    let (status, missing) = server.call("GET", "/v1/jobs/999", None);
    assert_eq!(status, 404);
    check(
        &missing,
        schema("/v1/jobs/{id}", "get", "404"),
        "GET /v1/jobs/999",
    );
    for (method, path, documented) in [
        (
            "GET",
            "/v1/jobs/abc".to_string(),
            ("/v1/jobs/{id}", "get", "400"),
        ),
        (
            "DELETE",
            format!("/v1/jobs/{id}?purge=maybe"),
            ("/v1/jobs/{id}", "delete", "400"),
        ),
        (
            "GET",
            "/v1/events?jobs=x".to_string(),
            ("/v1/events", "get", "400"),
        ),
    ] {
        let (status, answer) = server.call(method, &path, None);
        assert_eq!(
            status.to_string(),
            documented.2,
            "{method} {path}: {answer}"
        );
        check(
            &answer,
            schema(documented.0, documented.1, documented.2),
            &format!("{method} {path}"),
        );
    }
    assert_eq!(
        doc["components"]["securitySchemes"]["bearer"]["scheme"], "bearer",
        "the bearer scheme"
    );
    for (path, item) in paths {
        for (method, operation) in item.as_object().unwrap() {
            let responses = operation["responses"].as_object().unwrap();
            assert!(responses.contains_key("403"), "{method} {path}: no 403");
            if path != "/v1/health" {
                assert!(responses.contains_key("401"), "{method} {path}: no 401");
                assert!(
                    operation["security"].is_array(),
                    "{method} {path}: no security"
                );
            }
        }
    }
    assert!(paths["/v1/jobs"]["post"]["responses"]["408"].is_object());
    // The check can fail: a record with a wrong type, an unknown state, an extra field.
    let job_schema = schema("/v1/jobs/{id}", "get", "200");
    for (field, bad) in [
        ("id", Value::from("one")),
        ("state", Value::from("sleeping")),
        ("colour", Value::from("red")),
    ] {
        let mut wrong = ended.clone();
        wrong[field] = bad;
        assert!(
            conforms(&wrong, &job_schema, &doc, "wrong").is_err(),
            "{field}"
        );
    }
}

#[test]
fn a_body_that_arrives_too_slowly_is_refused_with_408() {
    use std::io::{Read, Write};
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &["--body-timeout", "1"]);
    let mut c = std::net::TcpStream::connect(server.host()).unwrap();
    let head = format!(
        "POST /v1/jobs HTTP/1.1\r\nHost: {}\r\nContent-Length: 200\r\n\r\n{{\"kind\":",
        server.host()
    );
    c.write_all(head.as_bytes()).unwrap();
    c.set_read_timeout(Some(std::time::Duration::from_secs(10)))
        .unwrap();
    let start = std::time::Instant::now();
    let mut reply = [0u8; 512];
    let n = c.read(&mut reply).unwrap();
    let reply = String::from_utf8_lossy(&reply[..n]);
    assert!(reply.starts_with("HTTP/1.1 408"), "{reply}");
    assert!(reply.contains("--body-timeout"), "{reply}");
    assert!(start.elapsed() < std::time::Duration::from_secs(5));
    assert_eq!(server.get("/v1/jobs").as_array().map(Vec::len), Some(0));
}

#[test]
fn serving_beyond_loopback_without_a_token_is_refused_at_start() {
    let dir = tempfile::tempdir().unwrap();
    common::refused(
        psonn()
            .args(["serve", "--listen", "0.0.0.0:0", "--data-dir"])
            .arg(dir.path()),
        "--listen: 0.0.0.0:0 is not a loopback address; serving beyond this machine needs --token-file",
    );
    let short = dir.path().join("short.token");
    std::fs::write(&short, "abc").unwrap();
    common::refused(
        psonn()
            .args(["serve", "--listen", "127.0.0.1:0", "--token-file"])
            .arg(&short),
        "at least 16 characters",
    );
}

#[test]
fn two_hundred_status_requests_and_twenty_submissions_during_a_job_all_succeed() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let running = server.submit(r#"{"kind": "train", "particles": 500, "iterations": 2000}"#);
    let failures = std::sync::atomic::AtomicUsize::new(0);
    let submitted = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for i in 0..220 {
            let (server, failures, submitted) = (&server, &failures, &submitted);
            s.spawn(move || {
                let ok = if i % 11 == 0 {
                    let body = format!(r#"{{"kind": "train", "iterations": 30, "seed": {i}}}"#);
                    let (status, v) = server.call("POST", "/v1/jobs", Some(&body));
                    if status == 201 {
                        submitted.lock().unwrap().push(v["id"].as_i64().unwrap());
                    }
                    status == 201
                } else {
                    server.call("GET", &format!("/v1/jobs/{running}"), None).0 == 200
                };
                if !ok {
                    failures.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                }
            });
        }
    });
    assert_eq!(failures.into_inner(), 0);
    let submitted = submitted.into_inner().unwrap();
    assert_eq!(submitted.len(), 20);
    for id in submitted.iter().chain([&running]) {
        assert_eq!(server.wait_end(*id, 300)["state"], "finished", "job {id}");
    }
    assert_eq!(server.get("/v1/jobs").as_array().unwrap().len(), 21);
}

#[test]
fn a_scalar_field_given_as_a_list_is_refused_like_a_repeated_flag_on_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let (status, answer) = server.call(
        "POST",
        "/v1/jobs",
        Some(r#"{"kind":"train","particles":[90,5],"iterations":5}"#),
    );
    assert_eq!(status, 400, "{answer}");
    assert_eq!(
        answer["error"], "particles: takes one value, got a list of 2",
        "{answer}"
    );
    // A repeatable flag takes a list, and a one-item list is the value itself.
    let id = server.submit(
        r#"{"kind":"train","particles":[6],"iterations":5,"range":["theta2=-18:18","l2=69:154"]}"#,
    );
    assert_eq!(server.wait_end(id, 60)["state"], "finished");
}

#[test]
fn over_long_strings_and_lists_are_refused_naming_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let long = "x".repeat(5000);
    let body = format!(r#"{{"kind":"train","layers":"{long}"}}"#);
    let (status, answer) = server.call("POST", "/v1/jobs", Some(&body));
    assert_eq!(status, 413, "{answer}");
    let error = answer["error"].as_str().unwrap();
    assert_eq!(
        error,
        "layers: a string of 5000 characters, over the limit of 4096"
    );
    let ranges: Vec<String> = (0..1001).map(|_| "\"a=0:1\"".to_string()).collect();
    let body = format!(r#"{{"kind":"train","range":[{}]}}"#, ranges.join(","));
    let (status, answer) = server.call("POST", "/v1/jobs", Some(&body));
    assert_eq!(status, 413, "{answer}");
    assert_eq!(answer["error"], "range: 1001 items, over the limit of 1000");
    assert_eq!(server.get("/v1/jobs").as_array().map(Vec::len), Some(0));
}

#[test]
fn a_state_space_model_trains_through_the_service_as_the_cli_trains_it() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let request = serde_json::json!({
        "kind": "train", "model": "ss", "lags": "1,1", "hidden": 3, "inputs": "u",
        "outputs": "y", "iterations": 20, "particles": 10,
        "data_csv": linear_record(200, 0.0, 0.0), "test_data_csv": linear_record(120, 2.0, 1.3),
    });
    let id = server.submit(&request.to_string());
    let job = server.wait_end(id, 120);
    assert_eq!(job["state"], "finished", "{job}");
    let result = server.get(&format!("/v1/jobs/{id}/result"));
    assert_eq!(result["summary"]["state_space"]["hidden"], 3);
    let files = dir.path().join("cli");
    std::fs::create_dir(&files).unwrap();
    for name in ["data_csv", "test_data_csv"] {
        std::fs::write(files.join(name), request[name].as_str().unwrap()).unwrap();
    }
    let path = |n: &str| files.join(n).display().to_string();
    let cli = cli_weights(&[
        "--model",
        "ss",
        "--lags",
        "1,1",
        "--hidden",
        "3",
        "--inputs",
        "u",
        "--outputs",
        "y",
        "--iterations",
        "20",
        "--particles",
        "10",
        "--data",
        &path("data_csv"),
        "--test-data",
        &path("test_data_csv"),
    ]);
    assert_eq!(weights(&result), cli);
}
