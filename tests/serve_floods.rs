//! Floods of `psonn serve` from one loopback client: event streams held open, request bodies
//! trickled a byte a second, idle keep-alive connections that reconnect when dropped, each
//! alone and all three at once. Under each, a prober's fresh connections to `GET /v1/health`
//! and `GET /` must all be answered, none reset, the 99th percentile within 100 ms. And ten
//! uploads of the largest body at once keep the server's memory under its documented bound.

mod common;
mod serve;

use std::io::{ErrorKind, Read, Write};
use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serve::Server;

/// Sockets a flood holds (the issue's 600 each: more than the service's 512 connections).
const SOCKETS: usize = 600;
/// The bound on the prober's 99th percentile.
const P99: Duration = Duration::from_millis(100);

/// One test at a time: each measures the server while it alone loads the machine.
static ALONE: Mutex<()> = Mutex::new(());

/// The documented bound on the server's memory with ten largest uploads in flight.
const UPLOAD_RSS_BYTES: u64 = 512 << 20;

/// Raises this process's open-file limit to its hard limit: the floods and the server (which
/// inherits it) hold a few thousand sockets.
fn enough_files() {
    let mut limit = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: plain system calls on a local struct.
    unsafe {
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut limit) == 0 {
            limit.rlim_cur = limit.rlim_max;
            libc::setrlimit(libc::RLIMIT_NOFILE, &limit);
        }
    }
}

/// A flood: `SOCKETS` connections, each sending `head` once it is open; `trickle` sends one
/// more byte on each every second. A connection the server closes is opened again.
fn flood(host: &str, head: String, trickle: bool, stop: &Arc<AtomicBool>) -> JoinHandle<()> {
    let (host, stop) = (host.to_string(), stop.clone());
    std::thread::spawn(move || {
        let mut sockets: Vec<Option<TcpStream>> = (0..SOCKETS).map(|_| None).collect();
        let mut last_trickle = Instant::now();
        let mut sink = [0u8; 4096];
        while !stop.load(Ordering::SeqCst) {
            let now = Instant::now();
            let drip = trickle && now.duration_since(last_trickle) >= Duration::from_secs(1);
            if drip {
                last_trickle = now;
            }
            for slot in sockets.iter_mut() {
                if slot.is_none() {
                    *slot = TcpStream::connect(&host).ok().and_then(|mut s| {
                        s.write_all(head.as_bytes()).ok()?;
                        s.set_nonblocking(true).ok()?;
                        Some(s)
                    });
                    continue;
                }
                let Some(s) = slot.as_mut() else { continue };
                let open = match s.read(&mut sink) {
                    Ok(0) => false,
                    Ok(_) => true,
                    Err(e) => e.kind() == ErrorKind::WouldBlock,
                };
                let open = open && (!drip || s.write_all(b" ").is_ok());
                if !open {
                    *slot = None;
                }
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    })
}

/// One probe on a fresh connection: its status and time, or what went wrong.
fn probe(host: &str, path: &str) -> (Duration, Result<u16, String>) {
    let start = Instant::now();
    let answer = (|| {
        let mut s = TcpStream::connect(host).map_err(|e| format!("connect: {e}"))?;
        s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
        let request = format!("GET {path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n");
        s.write_all(request.as_bytes())
            .map_err(|e| format!("send: {e}"))?;
        let mut reply = Vec::new();
        s.read_to_end(&mut reply)
            .map_err(|e| format!("read: {e}"))?;
        let text = String::from_utf8_lossy(&reply);
        text.split_whitespace()
            .nth(1)
            .and_then(|c| c.parse().ok())
            .ok_or_else(|| {
                format!(
                    "no status in {:?}",
                    text.chars().take(80).collect::<String>()
                )
            })
    })();
    (start.elapsed(), answer)
}

/// Runs the floods named by `heads` for their set-up time, then 100 probes alternating
/// `/v1/health` and `/`; returns the probes' report and whether each held.
fn under(server: &Server, heads: &[(&str, String, bool)]) -> Result<String, String> {
    let host = server.host();
    let stop = Arc::new(AtomicBool::new(false));
    let floods: Vec<_> = heads
        .iter()
        .map(|(_, head, trickle)| flood(&host, head.clone(), *trickle, &stop))
        .collect();
    std::thread::sleep(Duration::from_secs(3));
    let probes: Vec<_> = (0..100)
        .map(|k| {
            let p = probe(&host, if k % 2 == 0 { "/v1/health" } else { "/" });
            std::thread::sleep(Duration::from_millis(20));
            p
        })
        .collect();
    stop.store(true, Ordering::SeqCst);
    for f in floods {
        f.join().unwrap();
    }
    let mut times: Vec<Duration> = probes.iter().map(|p| p.0).collect();
    times.sort();
    let p99 = times[98];
    let failed: Vec<String> = probes
        .iter()
        .filter_map(|(t, a)| match a {
            Ok(200) => None,
            Ok(code) => Some(format!("{code} after {t:?}")),
            Err(e) => Some(format!("{e} after {t:?}")),
        })
        .collect();
    let names: Vec<&str> = heads.iter().map(|h| h.0).collect();
    let report = format!(
        "{}: 100 probes, median {:?}, p99 {p99:?}, max {:?}, {} failed {failed:?}",
        names.join(" + "),
        times[49],
        times[99],
        failed.len()
    );
    eprintln!("{report}");
    if failed.is_empty() && p99 <= P99 {
        Ok(report)
    } else {
        Err(report)
    }
}

fn streams(host: &str) -> (&'static str, String, bool) {
    let head = format!("GET /v1/events HTTP/1.1\r\nHost: {host}\r\n\r\n");
    ("event streams", head, false)
}

fn slow_bodies(host: &str) -> (&'static str, String, bool) {
    let head = format!(
        "POST /v1/jobs HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json\r\nContent-Length: 100000\r\n\r\n"
    );
    ("bodies a byte a second", head, true)
}

fn idle(host: &str) -> (&'static str, String, bool) {
    let head = format!("GET /v1/health HTTP/1.1\r\nHost: {host}\r\n\r\n");
    ("idle keep-alives", head, false)
}

#[test]
fn health_and_the_page_answer_within_100_ms_under_each_flood_and_all_three() {
    let _alone = ALONE.lock().unwrap_or_else(|e| e.into_inner());
    enough_files();
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let host = server.host();
    let results = [
        under(&server, &[streams(&host)]),
        under(&server, &[slow_bodies(&host)]),
        under(&server, &[idle(&host)]),
        under(&server, &[streams(&host), slow_bodies(&host), idle(&host)]),
    ];
    let failed: Vec<&String> = results.iter().filter_map(|r| r.as_ref().err()).collect();
    assert!(failed.is_empty(), "{failed:#?}");
}

/// The server's peak resident memory (VmHWM), bytes.
fn peak_memory(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let kb: u64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .expect("VmHWM in /proc/PID/status");
    kb * 1024
}

#[test]
fn ten_largest_uploads_at_once_are_all_checked_within_the_memory_bound() {
    let _alone = ALONE.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    // The first queued job starts running meanwhile: its memory counts too.
    let server = Server::start(dir.path(), &["--max-queued", "100"]);
    let host = server.host();
    // A data_csv as large as the default 16 MiB body allows (JSON escapes each newline).
    let mut csv = String::from("u,y\\n");
    let mut k = 0u64;
    while csv.len() < (16 << 20) - 4096 {
        k += 1;
        csv.push_str(&format!(
            "{:.3},{:.3}\\n",
            (k % 997) as f64 / 997.0,
            (k % 991) as f64 / 991.0
        ));
    }
    let body = format!(
        r#"{{"kind": "train", "data_csv": "{csv}", "inputs": "u", "outputs": "y", "layers": "1,4,1", "iterations": 10}}"#
    );
    assert!(body.len() <= 16 << 20, "{}", body.len());
    let before = peak_memory(server.pid());
    let statuses: Vec<u16> = std::thread::scope(|scope| {
        let posts: Vec<_> = (0..10)
            .map(|_| {
                scope.spawn(|| {
                    let (status, reply) = server.raw(
                        "POST",
                        "/v1/jobs",
                        &[&format!("Host: {host}"), "Content-Type: application/json"],
                        &body,
                    );
                    if status != 201 {
                        eprintln!("{status}: {}", reply.chars().take(300).collect::<String>());
                    }
                    status
                })
            })
            .collect();
        posts.into_iter().map(|p| p.join().unwrap()).collect()
    });
    let peak = peak_memory(server.pid());
    eprintln!(
        "ten uploads of {} bytes: statuses {statuses:?}, peak memory {} MB (before {} MB)",
        body.len(),
        peak >> 20,
        before >> 20
    );
    assert!(statuses.iter().all(|s| *s == 201), "{statuses:?}");
    assert!(peak < UPLOAD_RSS_BYTES, "peak {} MB", peak >> 20);
}

/// The first answer on `stream`: its head, and its body when it has a length (an event
/// stream's head alone).
fn first_answer(stream: &mut TcpStream) -> String {
    stream
        .set_read_timeout(Some(Duration::from_secs(20)))
        .unwrap();
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    while let Ok(n) = stream.read(&mut buf) {
        if n == 0 {
            break;
        }
        got.extend_from_slice(&buf[..n]);
        let text = String::from_utf8_lossy(&got).into_owned();
        if let Some((head, body)) = text.split_once("\r\n\r\n") {
            let lower = head.to_lowercase();
            if lower.contains("text/event-stream") {
                break;
            }
            let length = lower
                .lines()
                .find_map(|l| l.strip_prefix("content-length:"))
                .and_then(|v| v.trim().parse::<usize>().ok());
            if length.is_none_or(|n| body.len() >= n) {
                break;
            }
        }
    }
    String::from_utf8_lossy(&got).into_owned()
}

#[test]
fn a_body_slower_than_the_minimum_rate_is_cut_off_after_about_a_second() {
    let _alone = ALONE.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let host = server.host();
    let mut s = TcpStream::connect(&host).unwrap();
    let head = format!(
        "POST /v1/jobs HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json\r\nContent-Length: 100000\r\n\r\n"
    );
    s.write_all(head.as_bytes()).unwrap();
    let start = Instant::now();
    let trickle = s.try_clone().unwrap();
    std::thread::spawn(move || {
        let mut trickle = trickle;
        while trickle.write_all(b" ").is_ok() {
            std::thread::sleep(Duration::from_millis(300));
        }
    });
    let answer = first_answer(&mut s);
    let took = start.elapsed();
    assert!(answer.starts_with("HTTP/1.1 408"), "{answer}");
    assert!(answer.contains("--min-body-rate"), "{answer}");
    assert!(took < Duration::from_secs(3), "{took:?}");
}

#[test]
fn event_streams_past_the_budget_of_one_address_are_refused_and_the_page_still_answers() {
    let _alone = ALONE.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &[]);
    let host = server.host();
    let head = format!("GET /v1/events HTTP/1.1\r\nHost: {host}\r\n\r\n");
    let mut open = Vec::new();
    for k in 0..9 {
        let mut s = TcpStream::connect(&host).unwrap();
        s.write_all(head.as_bytes()).unwrap();
        let answer = first_answer(&mut s);
        if k < 8 {
            assert!(answer.starts_with("HTTP/1.1 200"), "stream {k}: {answer}");
        } else {
            assert!(answer.starts_with("HTTP/1.1 429"), "stream {k}: {answer}");
            assert!(answer.to_lowercase().contains("retry-after: 5"), "{answer}");
            assert!(answer.contains("limit for one address"), "{answer}");
        }
        open.push(s);
    }
    assert_eq!(probe(&host, "/").1, Ok(200));
    // Closing one frees its place.
    drop(open.remove(0));
    std::thread::sleep(Duration::from_millis(300));
    let mut s = TcpStream::connect(&host).unwrap();
    s.write_all(head.as_bytes()).unwrap();
    let answer = first_answer(&mut s);
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
}
