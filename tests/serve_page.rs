//! The status page at `/`, rendered by headless Chromium (Debian's `chromium`): jobs with
//! state and progress, and each job's convergence curve as inline SVG. Skipped with a notice
//! where Chromium is not installed, unless PSONN_REQUIRE_CHROMIUM=1 (CI), where that fails.

mod common;
mod serve;

use std::path::PathBuf;
use std::process::Command;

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

/// Runs `tests/page/status-page.mjs` (Playwright driving Chromium): its JSON report.
fn drive_page(dir: &std::path::Path, url: &str, jobs: &serde_json::Value) -> serde_json::Value {
    let o = Command::new("node")
        .arg(dir.join("status-page.mjs"))
        .args([url, &jobs.to_string()])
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

    let seen = drive_page(&tools, &format!("{}/", server.url), &jobs);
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
