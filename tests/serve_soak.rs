//! A bounded soak of `psonn serve`: a mixed load (submissions, listings, status reads, event
//! streams, cancels) for three phases, with a graceful restart after the first and a crash
//! (kill -9) after the second; then every submitted job must be there once, ended, and replies
//! must have been quick. `PSONN_SOAK_SECONDS` sets the length of each phase: 5 s by default,
//! 20 s in CI (a minute in all).

mod common;
mod serve;

use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::Value;

use serve::Server;

/// What the load saw: every submitted id and every reply's time.
#[derive(Default)]
struct Seen {
    submitted: Vec<i64>,
    latencies: Vec<Duration>,
    failures: Vec<String>,
}

fn timed(seen: &Mutex<Seen>, what: &str, f: impl FnOnce() -> (u16, Value)) -> Option<Value> {
    let start = Instant::now();
    let (status, value) = f();
    let mut s = seen.lock().unwrap();
    s.latencies.push(start.elapsed());
    if !(200..300).contains(&status) && status != 409 {
        s.failures.push(format!("{what}: {status} {value}"));
        return None;
    }
    Some(value)
}

/// Runs the load against `server` until `stop`.
fn load(server: &Server, seen: &Arc<Mutex<Seen>>, stop: &Arc<AtomicBool>) {
    std::thread::scope(|scope| {
        // Submissions, one every 150 ms, small enough that the queue drains.
        scope.spawn(|| {
            let mut k = 0;
            while !stop.load(Ordering::SeqCst) {
                k += 1;
                let body = format!(
                    r#"{{"kind": "train", "iterations": {}, "seed": {k}}}"#,
                    40 + k % 5 * 20
                );
                if let Some(job) = timed(seen, "submit", || {
                    server.call("POST", "/v1/jobs", Some(&body))
                }) {
                    if let Some(id) = job["id"].as_i64() {
                        seen.lock().unwrap().submitted.push(id);
                    }
                }
                std::thread::sleep(Duration::from_millis(150));
            }
        });
        // Listings and status reads.
        for _ in 0..2 {
            scope.spawn(|| {
                while !stop.load(Ordering::SeqCst) {
                    timed(seen, "list", || {
                        server.call("GET", "/v1/jobs?limit=50", None)
                    });
                    let last = seen.lock().unwrap().submitted.last().copied();
                    if let Some(id) = last {
                        timed(seen, "status", || {
                            server.call("GET", &format!("/v1/jobs/{id}"), None)
                        });
                    }
                    timed(seen, "health", || server.call("GET", "/v1/health", None));
                    std::thread::sleep(Duration::from_millis(20));
                }
            });
        }
        // Cancels of every seventh job.
        scope.spawn(|| {
            let mut cancelled = BTreeSet::new();
            while !stop.load(Ordering::SeqCst) {
                let ids = seen.lock().unwrap().submitted.clone();
                for id in ids.into_iter().filter(|id| id % 7 == 0) {
                    if cancelled.insert(id) {
                        timed(seen, "cancel", || {
                            server.call("DELETE", &format!("/v1/jobs/{id}"), None)
                        });
                    }
                }
                std::thread::sleep(Duration::from_millis(300));
            }
        });
        // Event streams of recent jobs, read to their end.
        scope.spawn(|| {
            while !stop.load(Ordering::SeqCst) {
                let last = seen.lock().unwrap().submitted.last().copied();
                match last {
                    Some(id) => {
                        let events = server.events(id);
                        if events.is_empty() {
                            seen.lock()
                                .unwrap()
                                .failures
                                .push(format!("job {id}: no events"));
                        }
                    }
                    None => std::thread::sleep(Duration::from_millis(50)),
                }
            }
        });
    });
}

/// How the server goes down between two phases of load.
enum Restart {
    /// SIGTERM: a graceful shutdown.
    Graceful,
    /// SIGKILL: a crash.
    Crash,
}

#[test]
fn a_minute_of_mixed_load_around_a_restart_and_a_crash_loses_no_job_and_answers_quickly() {
    let phase = Duration::from_secs_f64(
        std::env::var("PSONN_SOAK_SECONDS")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(5.0),
    );
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let seen = Arc::new(Mutex::new(Seen::default()));
    let mut server = Server::start(&data, &[]);
    // Three phases: a graceful restart after the first, a crash (kill -9) after the second.
    for restart in [Some(Restart::Graceful), Some(Restart::Crash), None] {
        let stop = Arc::new(AtomicBool::new(false));
        let stopper = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                std::thread::sleep(phase);
                stop.store(true, Ordering::SeqCst);
            })
        };
        load(&server, &seen, &stop);
        stopper.join().unwrap();
        match restart {
            // Running jobs go back to the queue and resume from their checkpoints.
            Some(Restart::Graceful) => assert_eq!(server.terminate(), Some(0)),
            Some(Restart::Crash) => server.kill(),
            None => continue,
        }
        server = Server::start(&data, &[]);
    }
    let seen = seen.lock().unwrap();
    assert!(seen.failures.is_empty(), "{:#?}", seen.failures);
    // Every submitted job is there once, and ends.
    for &id in &seen.submitted {
        let job = server.wait_end(id, 300);
        assert!(
            matches!(job["state"].as_str(), Some("finished" | "cancelled")),
            "{job}"
        );
    }
    let mut listed = Vec::new();
    let mut after = 0;
    loop {
        let page = server.get(&format!("/v1/jobs?limit=1000&after={after}"));
        let ids: Vec<i64> = page
            .as_array()
            .unwrap()
            .iter()
            .map(|j| j["id"].as_i64().unwrap())
            .collect();
        let Some(&last) = ids.last() else { break };
        listed.extend(ids);
        after = last;
    }
    let submitted: BTreeSet<i64> = seen.submitted.iter().copied().collect();
    assert_eq!(submitted.len(), seen.submitted.len(), "an id given twice");
    assert_eq!(listed.iter().copied().collect::<BTreeSet<_>>(), submitted);
    assert_eq!(listed.len(), submitted.len(), "a job listed twice");
    let mut latencies = seen.latencies.clone();
    latencies.sort();
    let p99 = latencies[latencies.len() * 99 / 100];
    let max = latencies[latencies.len() - 1];
    eprintln!(
        "soak: {} jobs, {} replies, p50 {:?}, p99 {:?}, max {:?}",
        submitted.len(),
        latencies.len(),
        latencies[latencies.len() / 2],
        p99,
        max
    );
    assert!(p99 < Duration::from_secs(1), "p99 {p99:?}");
}
