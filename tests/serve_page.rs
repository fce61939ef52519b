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
fn drive_page(dir: &std::path::Path, url: &str, finished: i64, running: i64) -> serde_json::Value {
    let o = Command::new("node")
        .arg(dir.join("status-page.mjs"))
        .args([url, &finished.to_string(), &running.to_string()])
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
fn the_status_page_shows_jobs_and_curves_and_follows_progress_live() {
    let Some(tools) = page_tools() else { return };
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let finished = server.submit(r#"{"kind": "train", "iterations": 300, "seed": 3}"#);
    server.wait_end(finished, 60);
    let running = server.submit(r#"{"kind": "train", "particles": 3000, "iterations": 1000000}"#);
    server.wait_for(running, 60, |j| j["progress"]["done"].as_u64() > Some(0));

    let seen = drive_page(&tools, &format!("{}/", server.url), finished, running);
    assert_ne!(seen["before"], seen["after"], "{seen}");
    assert_eq!(seen["finishedSteps"], "300/300", "{seen}");
    assert!(
        seen["health"].as_str().unwrap().starts_with("psonn "),
        "{seen}"
    );
    server.call("DELETE", &format!("/v1/jobs/{running}"), None);
}
