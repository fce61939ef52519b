//! A real `psonn serve` on a random loopback port, and a small JSON client for it.

#![allow(
    dead_code,
    reason = "each test file uses the helpers it needs, not all of them"
)]

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

/// A running server; killed (SIGKILL) when dropped.
pub struct Server {
    child: Child,
    /// `http://127.0.0.1:PORT`.
    pub url: String,
    /// The bearer token it was started with.
    pub token: Option<String>,
}

impl Server {
    /// Starts `psonn serve --listen 127.0.0.1:0 --data-dir DIR --backend cpu` with `extra`
    /// flags and waits for its address.
    pub fn start(data_dir: &Path, extra: &[&str]) -> Self {
        Self::try_start(data_dir, "cpu", extra).expect("psonn serve started")
    }

    /// Starts on `backend` (quiet: no access log); None when the server ended before listening
    /// (no such backend here).
    pub fn try_start(data_dir: &Path, backend: &str, extra: &[&str]) -> Option<Self> {
        Self::spawn(
            data_dir,
            backend,
            &[&["--quiet"], extra].concat(),
            Stdio::inherit(),
        )
    }

    /// Starts with `extra` flags and `stderr` as given.
    pub fn spawn(data_dir: &Path, backend: &str, extra: &[&str], stderr: Stdio) -> Option<Self> {
        let mut child = Command::new(env!("CARGO_BIN_EXE_psonn"))
            .args(["serve", "--listen", "127.0.0.1:0", "--backend", backend])
            .arg("--data-dir")
            .arg(data_dir)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(stderr)
            .spawn()
            .expect("start psonn serve");
        let stdout = child.stdout.take().expect("stdout");
        let mut line = String::new();
        BufReader::new(stdout)
            .read_line(&mut line)
            .expect("read the listening line");
        if line.is_empty() {
            let _ = child.wait();
            return None;
        }
        let url = line
            .split_whitespace()
            .find(|w| w.starts_with("http://"))
            .unwrap_or_else(|| panic!("no address in {line:?}"))
            .to_string();
        Some(Self {
            child,
            url,
            token: None,
        })
    }

    /// The same, with a token file.
    pub fn start_with_token(data_dir: &Path, token: &str) -> Self {
        let file = data_dir.with_extension("token");
        std::fs::write(&file, format!("{token}\n")).unwrap();
        let mut s = Self::start(data_dir, &["--token-file", file.to_str().unwrap()]);
        s.token = Some(token.to_string());
        s
    }

    /// Sends one request as raw HTTP/1.1 with exactly `headers` (a client may set `Host` and
    /// `Origin` to anything): the status and the body.
    pub fn raw(&self, method: &str, path: &str, headers: &[&str], body: &str) -> (u16, String) {
        use std::io::{Read, Write};
        let addr = self.url.trim_start_matches("http://");
        let mut stream = std::net::TcpStream::connect(addr).expect("connect");
        stream
            .set_read_timeout(Some(Duration::from_secs(30)))
            .unwrap();
        let mut request = format!("{method} {path} HTTP/1.1\r\n");
        for h in headers {
            request.push_str(&format!("{h}\r\n"));
        }
        request.push_str(&format!(
            "Content-Length: {}\r\nConnection: close\r\n\r\n{body}",
            body.len()
        ));
        stream.write_all(request.as_bytes()).expect("send");
        let mut reply = String::new();
        stream.read_to_string(&mut reply).expect("read the reply");
        let status = reply
            .split_whitespace()
            .nth(1)
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("no status in {reply:?}"));
        let body = reply
            .split_once("\r\n\r\n")
            .map_or("", |(_, b)| b)
            .to_string();
        (status, body)
    }

    /// The server's process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The server's `host:port`.
    pub fn host(&self) -> String {
        self.url.trim_start_matches("http://").to_string()
    }

    /// Kills the process and returns what it wrote on stderr (when started with a pipe there).
    pub fn kill_and_read_stderr(mut self) -> String {
        use std::io::Read;
        let _ = self.child.kill();
        let mut text = String::new();
        if let Some(mut e) = self.child.stderr.take() {
            let _ = e.read_to_string(&mut text);
        }
        let _ = self.child.wait();
        text
    }

    /// Kills the process at once (no shutdown: as a crash).
    pub fn kill(mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Sends SIGTERM and waits for the process to end: its exit code.
    pub fn terminate(mut self) -> Option<i32> {
        let pid = self.child.id().to_string();
        let sent = Command::new("kill").args(["-TERM", &pid]).status();
        assert!(sent.is_ok_and(|s| s.success()), "kill -TERM {pid}");
        let start = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().expect("wait") {
                return status.code();
            }
            assert!(
                start.elapsed() < Duration::from_secs(30),
                "no exit 30 s after SIGTERM"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// `METHOD /path` with an optional JSON body: (status, JSON body).
    pub fn call(&self, method: &str, path: &str, body: Option<&str>) -> (u16, Value) {
        let mut req =
            ureq::request(method, &format!("{}{path}", self.url)).timeout(Duration::from_secs(60));
        if let Some(t) = &self.token {
            req = req.set("Authorization", &format!("Bearer {t}"));
        }
        let result = match body {
            Some(b) => req.set("Content-Type", "application/json").send_string(b),
            None => req.call(),
        };
        let response = match result {
            Ok(r) => r,
            Err(ureq::Error::Status(_, r)) => r,
            Err(e) => panic!("{method} {path}: {e}"),
        };
        let status = response.status();
        let text = response.into_string().unwrap_or_default();
        let value = serde_json::from_str(&text).unwrap_or(Value::String(text));
        (status, value)
    }

    /// `GET path`, expecting 200.
    pub fn get(&self, path: &str) -> Value {
        let (status, v) = self.call("GET", path, None);
        assert_eq!(status, 200, "GET {path}: {v}");
        v
    }

    /// Submits a job, expecting 201; its id.
    pub fn submit(&self, body: &str) -> i64 {
        let (status, v) = self.call("POST", "/v1/jobs", Some(body));
        assert_eq!(status, 201, "POST {body}: {v}");
        v["id"].as_i64().unwrap()
    }

    /// Polls a job until `done(job)` or the timeout.
    pub fn wait_for(&self, id: i64, timeout_s: u64, done: impl Fn(&Value) -> bool) -> Value {
        let start = Instant::now();
        loop {
            let job = self.get(&format!("/v1/jobs/{id}"));
            if done(&job) {
                return job;
            }
            assert!(
                start.elapsed() < Duration::from_secs(timeout_s),
                "job {id} still {job} after {timeout_s} s"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Polls until the job has ended (finished, failed, cancelled).
    pub fn wait_end(&self, id: i64, timeout_s: u64) -> Value {
        self.wait_for(id, timeout_s, |j| {
            matches!(
                j["state"].as_str(),
                Some("finished" | "failed" | "cancelled")
            )
        })
    }

    /// The server-sent events of a job until the stream ends: (event, data).
    pub fn events(&self, id: i64) -> Vec<(String, Value)> {
        events(&self.url, id)
    }

    /// The server-sent events of the stream at `path` until it ends: (event, data).
    pub fn stream(&self, path: &str) -> Vec<(String, Value)> {
        stream(&format!("{}{path}", self.url))
    }
}

/// The server-sent events of job `id` at `url` until the stream ends: (event, data).
pub fn events(url: &str, id: i64) -> Vec<(String, Value)> {
    stream(&format!("{url}/v1/jobs/{id}/events"))
}

/// The server-sent events of the stream at `address` until it ends: (event, data).
pub fn stream(address: &str) -> Vec<(String, Value)> {
    {
        let response = ureq::get(address)
            .timeout(Duration::from_secs(120))
            .call()
            .expect("events");
        let mut out = Vec::new();
        let mut event = String::new();
        for line in BufReader::new(response.into_reader()).lines() {
            let line = line.expect("event line");
            if let Some(e) = line.strip_prefix("event: ") {
                event = e.to_string();
            } else if let Some(d) = line.strip_prefix("data: ") {
                out.push((event.clone(), serde_json::from_str(d).expect("event JSON")));
            }
        }
        out
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
