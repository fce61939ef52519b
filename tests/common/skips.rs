//! Checks that could not run here, said once per test binary on stderr (past the harness's
//! capture) with their count, when the binary exits.
//!
//! Two kinds: a check that needs a GPU adapter where there is none (a failure instead under
//! `PSONN_REQUIRE_GPU=1`, as in CI), and a check of a promise this adapter does not make
//! (whole-run bit identity on an adapter held to the bounds) or of a heavy case left to CI
//! (`PSONN_HEAVY_TESTS=1`).

use std::io::Write;
use std::sync::{Mutex, Once};

static SKIPS: Mutex<Vec<String>> = Mutex::new(Vec::new());
static AT_EXIT: Once = Once::new();

/// True under `PSONN_REQUIRE_GPU=1`: a missing adapter fails the tests.
pub fn gpu_required() -> bool {
    std::env::var("PSONN_REQUIRE_GPU").as_deref() == Ok("1")
}

/// True under `PSONN_HEAVY_TESTS=1`: the slow cases run too.
pub fn heavy() -> bool {
    std::env::var("PSONN_HEAVY_TESTS").as_deref() == Ok("1")
}

/// Records a check skipped for lack of an adapter (`why`); fails under `PSONN_REQUIRE_GPU=1`.
pub fn no_adapter(check: &str, why: &str) {
    assert!(!gpu_required(), "PSONN_REQUIRE_GPU=1 but {check}: {why}");
    record(format!("no GPU adapter ({why})"));
}

/// Records a check that does not apply here, for `why` (not a failure under any variable).
pub fn not_here(why: &str) {
    record(why.to_string());
}

fn record(reason: String) {
    if let Ok(mut v) = SKIPS.lock() {
        v.push(reason);
    }
    AT_EXIT.call_once(|| {
        // SAFETY: `report` is a plain `extern "C"` function with no arguments that only
        // locks a static and writes to stderr; atexit runs it once, after the tests.
        unsafe {
            libc::atexit(report);
        }
    });
}

extern "C" fn report() {
    let Ok(skips) = SKIPS.lock() else { return };
    let binary = std::env::current_exe()
        .ok()
        .and_then(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .map(|s| {
            s.rsplit_once('-')
                .map_or(s.clone(), |(name, _)| name.to_string())
        })
        .unwrap_or_default();
    let mut reasons: Vec<(&String, usize)> = Vec::new();
    for r in skips.iter() {
        match reasons.iter_mut().find(|(seen, _)| *seen == r) {
            Some((_, n)) => *n += 1,
            None => reasons.push((r, 1)),
        }
    }
    let mut err = std::io::stderr().lock();
    for (reason, n) in reasons {
        let _ = writeln!(err, "notice: {binary}: {n} check(s) skipped: {reason}");
    }
}

/// What the GPU adapter here promises, or `None` (recorded as a skip of `check`) without one.
pub fn gpu_adapter(check: &str) -> Option<psonn::backend::Agreement> {
    match psonn::backend::gpu::GpuBackend::new(None, false) {
        Ok(g) => Some(g.agreement()),
        Err(e) => {
            no_adapter(check, &e.to_string());
            None
        }
    }
}

/// True when the adapter here promises bit identity; otherwise records that `check` does not
/// apply.
pub fn bit_identical(agreement: psonn::backend::Agreement, check: &str) -> bool {
    let promised = agreement == psonn::backend::Agreement::BitIdentical;
    if !promised {
        not_here(&format!(
            "{check}: bit identity is promised on Vulkan lavapipe only"
        ));
    }
    promised
}
