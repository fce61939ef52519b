//! The status page at `/`, rendered by headless Chromium (Debian's `chromium`): jobs with
//! state and progress, and each job's convergence curve as inline SVG. Skipped with a notice
//! where Chromium is not installed, unless PSONN_REQUIRE_CHROMIUM=1 (CI), where that fails.

mod common;
mod serve;

use std::path::PathBuf;
use std::process::Command;
use std::sync::Mutex;

use serve::Server;

/// The page test's folder, when Chromium and playwright-core are installed.
fn page_tools() -> Option<PathBuf> {
    let browser = std::env::var_os("PSONN_CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/page");
    let missing = if !browser.exists() {
        format!("{} not found", browser.display())
    } else if !dir.join("node_modules/playwright-core").exists() {
        "playwright-core not installed (npm ci --prefix tests/page)".to_string()
    } else {
        return Some(dir);
    };
    assert!(
        std::env::var("PSONN_REQUIRE_CHROMIUM").as_deref() != Ok("1"),
        "PSONN_REQUIRE_CHROMIUM=1 but {missing}"
    );
    common::skips::not_here(&format!("the status page in Chromium: {missing}"));
    None
}

/// One page check at a time: each runs a service with a job on one core and a browser on the
/// other, and the second test's timings are only meaningful with the machine that shape.
static ONE_BROWSER: Mutex<()> = Mutex::new(());

/// Runs `tests/page/<script>` (Playwright driving Chromium) with `args`: its JSON report.
fn drive_page(dir: &std::path::Path, script: &str, args: &[&str]) -> serde_json::Value {
    let o = Command::new("node")
        .arg(dir.join(script))
        .args(args)
        .output()
        .expect("run node");
    assert!(
        o.status.success(),
        "status page check failed: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("the check's JSON report")
}

#[test]
fn the_status_page_lists_follows_shows_cancels_and_compares_jobs() {
    let Some(tools) = page_tools() else { return };
    let _one = ONE_BROWSER.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let train = server.submit(r#"{"kind": "train", "iterations": 3000, "seed": 3}"#);
    let bp = server.submit(r#"{"kind": "train", "method": "bp", "iterations": 3000, "seed": 3}"#);
    let sweep = server.submit(
        r#"{"kind": "sweep", "particles": "10,20", "hidden": "3,4", "seeds": 1, "iterations": 50}"#,
    );
    let scara = server.submit(
        r#"{"kind": "tune", "plant": "scara", "joint": "both", "iterations": 100, "particles": 8}"#,
    );
    for id in [train, bp, sweep, scara] {
        assert_eq!(server.wait_end(id, 120)["state"], "finished");
    }
    let running = server.submit(r#"{"kind": "train", "particles": 3000, "iterations": 1000000}"#);
    server.wait_for(running, 60, |j| j["progress"]["done"].as_u64() > Some(0));
    let jobs = serde_json::json!({
        "train": train, "bp": bp, "sweep": sweep, "scara": scara, "running": running,
    });

    let seen = drive_page(
        &tools,
        "status-page.mjs",
        &[&format!("{}/", server.url), &jobs.to_string()],
    );
    assert_ne!(seen["before"], seen["after"], "live progress: {seen}");
    assert_eq!(seen["trainSteps"], "3000/3000", "{seen}");
    assert_eq!(
        seen["rowOrder"],
        serde_json::json!([running, scara, sweep, bp, train]),
        "newest first"
    );
    assert_eq!(
        seen["sweepRows"],
        serde_json::json!([sweep]),
        "the kind filter"
    );
    assert!(
        seen["health"].as_str().unwrap().starts_with("psonn "),
        "{seen}"
    );
    assert_eq!(seen["compared"], 2, "{seen}");
    // Summary tables fit the 1400 px window (nothing cut off at its edge).
    for (view, width) in seen["widest"].as_object().unwrap() {
        assert!(
            width.as_f64().unwrap() <= seen["window"].as_f64().unwrap(),
            "the {view} summary is {width} px wide: {seen}"
        );
    }
    assert!(
        seen["narrowLogTicks"].as_array().unwrap().len() >= 2,
        "a log axis within a decade has labels: {seen}"
    );
    let legend = seen["compareLegend"].to_string();
    assert!(
        legend.contains(&format!("job {train}")) && legend.contains("bp"),
        "{legend}"
    );
    // Tick labels stay short, and iteration ticks are integers.
    for tick in seen["trainTicks"].as_array().unwrap() {
        let t = tick.as_str().unwrap();
        assert!(t.len() <= 24, "a long label: {t}");
        assert!(!t.contains("0000000"), "an unrounded tick: {t}");
    }
    assert!(
        seen["trainTicks"]
            .as_array()
            .unwrap()
            .iter()
            .any(|t| t == "3000"),
        "{seen}"
    );
    assert!(
        seen["summary"].as_str().unwrap().contains("final_e_t"),
        "{seen}"
    );
    assert_eq!(seen["gridCells"], 4, "a 2 × 2 grid: {seen}");
    assert!(
        seen["sweepPictures"]
            .to_string()
            .contains("e_t-heatmap.svg"),
        "{seen}"
    );
    assert_eq!(
        seen["scaraLegend"],
        serde_json::json!(["joint 1", "joint 2"]),
        "{seen}"
    );
    assert_eq!(seen["cancelled"], true, "{seen}");
    assert_eq!(
        seen["errors"],
        serde_json::json!([]),
        "script errors: {seen}"
    );
    assert_eq!(
        server.get(&format!("/v1/jobs/{running}"))["state"],
        "cancelled"
    );
}

#[test]
fn with_twenty_unfinished_jobs_every_view_loads_within_a_second_and_a_tune_is_drawn_as_steps() {
    let Some(tools) = page_tools() else { return };
    let _one = ONE_BROWSER.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    // The running job takes one core, the browser the other (a page is usually on another
    // machine than the service's work).
    let server = Server::start(dir.path(), &["--threads", "1"]);
    let tune = server.submit(
        r#"{"kind": "tune", "plant": "scara", "joint": "1", "iterations": 15, "particles": 8}"#,
    );
    let train = server.submit(r#"{"kind": "train", "iterations": 300, "seed": 2}"#);
    for id in [tune, train] {
        assert_eq!(server.wait_end(id, 120)["state"], "finished");
    }
    // One running job and nineteen waiting behind it on the one worker.
    let unfinished: Vec<i64> = (0..20)
        .map(|seed| {
            server.submit(&format!(
                r#"{{"kind": "train", "particles": 2000, "iterations": 1000000, "seed": {seed}}}"#
            ))
        })
        .collect();
    let running = unfinished[0];
    server.wait_for(running, 60, |j| j["progress"]["done"].as_u64() > Some(0));
    let jobs = serde_json::json!({
        "unfinished": unfinished, "running": running, "tune": tune, "train": train,
    });
    let picture = dir.path().join("many-jobs.png");
    let seen = drive_page(
        &tools,
        "many-jobs.mjs",
        &[
            &format!("{}/", server.url),
            &jobs.to_string(),
            &picture.display().to_string(),
        ],
    );
    eprintln!("the page with 20 unfinished jobs: {seen}");
    // The page's first load includes the browser's navigation on this loaded 2-core machine;
    // a page stalled on its connections took 15 s and more.
    assert!(seen["firstLoadMs"].as_f64().unwrap() < 5000.0, "{seen}");
    assert!(seen["healthMs"].as_f64().unwrap() < 1000.0, "{seen}");
    for (view, ms) in seen["views"].as_object().unwrap() {
        assert!(
            ms.as_f64().unwrap() < 1000.0,
            "the {view} view took {ms} ms: {seen}"
        );
    }
    assert_eq!(seen["views"].as_object().unwrap().len(), 5, "{seen}");
    let segments = &seen["tuneSegments"][0];
    assert!(
        segments["points"].as_u64().unwrap() >= 16,
        "the whole history: {seen}"
    );
    assert_eq!(
        segments["sloped"], 0,
        "a best so far is drawn as steps: {seen}"
    );
    assert!(
        std::fs::metadata(&picture).unwrap().len() > 10_000,
        "a screenshot"
    );
    assert_eq!(
        seen["errors"],
        serde_json::json!([]),
        "script errors: {seen}"
    );
}

#[test]
fn a_token_service_s_page_opened_without_its_token_says_so_at_once() {
    let Some(tools) = page_tools() else { return };
    let _one = ONE_BROWSER.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start_with_token(&dir.path().join("data"), "s3cret-token-for-the-page");
    let seen = drive_page(&tools, "token-page.mjs", &[&format!("{}/", server.url)]);
    let error = seen["error"].as_str().unwrap();
    assert!(error.contains("/?token="), "{seen}");
    assert!(!error.contains("s3cret"), "{seen}");
    assert_eq!(
        seen["errors"],
        serde_json::json!([]),
        "script errors: {seen}"
    );
}
