//! `psonn serve`: the training service. One process owns the backend (GPU context and compiled
//! pipelines, or the CPU workers), created once and reused by every job; jobs come in over a
//! JSON HTTP API, wait in an SQLite queue and run in submission order.
//!
//! * [`api`]: routes, token check, JSON errors; [`page`]: the status page;
//! * [`request`]: a request is the CLI's flags of a command, parsed and checked by the CLI's
//!   own parser and the library's validation;
//! * [`store`]: the persistent queue; [`worker`]: runs jobs, resumes them after a restart;
//! * [`events`]: progress fanned out to server-sent event streams.
//!
//! axum (on tokio) serves HTTP: it is the maintained Rust server with server-sent events and
//! body limits built in; rusqlite with its bundled SQLite keeps the queue in one file with no
//! server to run. Jobs themselves run on plain threads: they are CPU- or GPU-bound, not async.

mod api;
mod events;
mod http;
mod page;
mod request;
mod store;
mod worker;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use clap::Args;

use psonn::backend::{self, Backend, BackendChoice};
use psonn::{ConfigError, Error};

use crate::commands::common::CommonArgs;
use crate::terminal::{note, say};
use api::{Api, Limits, UploadBudget};
use store::Store;
use worker::Shared;

/// Flags of `psonn serve`.
#[derive(Args, Debug)]
pub struct ServeArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Address to listen on; anything but loopback needs --token-file. Port 0 picks a free one.
    #[arg(long, default_value = "127.0.0.1:7878")]
    listen: String,
    /// The queue database and the jobs' folders (default: --out, else psonn-data).
    #[arg(long, value_name = "DIR")]
    data_dir: Option<PathBuf>,
    /// A file holding the bearer token every /v1 request must carry.
    #[arg(long, value_name = "FILE")]
    token_file: Option<PathBuf>,
    /// Jobs run at once (CPU backend only; a GPU runs one job at a time). Each worker gets
    /// --threads threads, by default the cores divided among the workers.
    #[arg(long, default_value_t = 1)]
    workers: usize,
    /// Largest request body in bytes (inline CSV data included).
    #[arg(long, default_value_t = 16 << 20)]
    max_body: usize,
    /// Largest job: particles × parameters × samples.
    #[arg(long, default_value_t = 100_000_000_000)]
    max_size: u64,
    /// Most iterations a job may run.
    #[arg(long, default_value_t = 1_000_000)]
    max_iterations: u64,
    /// Most memory a job may hold (swarm and data), bytes.
    #[arg(long, default_value_t = 8 << 30)]
    max_memory: u64,
    /// Most runs in one job (a sweep's cells).
    #[arg(long, default_value_t = 10_000)]
    max_cells: u64,
    /// Most jobs waiting in the queue; a submission past it is refused.
    #[arg(long, default_value_t = 1_000)]
    max_queued: u64,
    /// Keep only the newest N ended jobs (rows and folders); older ones are removed at start and
    /// after each job. Without it every job is kept.
    #[arg(long, value_name = "N")]
    keep_finished: Option<u64>,
    /// Seconds a client may take to send a request's headers before its connection is closed.
    #[arg(long, default_value_t = 10.0, value_name = "SECONDS")]
    header_timeout: f64,
    /// Seconds a client may take to send a request's body (408 past it).
    #[arg(long, default_value_t = 30.0, value_name = "SECONDS")]
    body_timeout: f64,
    /// The slowest a request body may arrive after its first second, bytes per second (408
    /// when it falls behind; 0: only --body-timeout bounds it).
    #[arg(long, default_value_t = 16_384, value_name = "BYTES_PER_S")]
    min_body_rate: u64,
}

impl ServeArgs {
    /// The address to listen on: `IP:PORT`, or a host name (`localhost:7878`) resolved to its
    /// first address.
    fn listen(&self) -> Result<SocketAddr, ConfigError> {
        use std::net::ToSocketAddrs;
        let refused = || {
            ConfigError::new(
                "listen",
                format!(
                    "expected IP:PORT or HOST:PORT such as 127.0.0.1:7878, got '{}'",
                    self.listen
                ),
            )
        };
        if let Ok(addr) = self.listen.parse() {
            return Ok(addr);
        }
        let mut addrs = self.listen.to_socket_addrs().map_err(|_| refused())?;
        // A name that means this machine is served on its IPv4 loopback first.
        let all: Vec<SocketAddr> = addrs.by_ref().collect();
        all.iter()
            .find(|a| a.is_ipv4())
            .or(all.first())
            .copied()
            .ok_or_else(refused)
    }

    fn token(&self, addr: SocketAddr) -> Result<Option<String>, ConfigError> {
        let token = match &self.token_file {
            None => None,
            Some(path) => {
                let text = std::fs::read_to_string(path).map_err(|e| {
                    ConfigError::new("token-file", format!("{}: {e}", path.display()))
                })?;
                let token = text.trim().to_string();
                if token.len() < 16 {
                    return Err(ConfigError::new(
                        "token-file",
                        format!(
                            "{}: the token must be at least 16 characters, got {}",
                            path.display(),
                            token.len()
                        ),
                    ));
                }
                Some(token)
            }
        };
        if token.is_none() && !addr.ip().is_loopback() {
            return Err(ConfigError::new(
                "listen",
                format!("{addr} is not a loopback address; serving beyond this machine needs --token-file"),
            ));
        }
        Ok(token)
    }

    /// One backend per worker: the CPU's cores divided among them, or the one GPU.
    fn backends(&self) -> Result<Vec<Box<dyn Backend>>, Error> {
        if self.workers == 0 || self.workers > 64 {
            return Err(ConfigError::new(
                "workers",
                format!("must be 1 to 64, got {}", self.workers),
            )
            .into());
        }
        let choice = BackendChoice::parse(&self.common.backend)?;
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let threads = match self.common.threads {
            0 => (cores / self.workers).max(1),
            n => n,
        };
        let options = self.common.backend_options(threads)?;
        let (first, notice) = backend::select(choice, &options)?;
        if let (Some(n), false) = (notice, self.common.quiet) {
            note!("{n}");
        }
        if first.info().kind != "cpu" {
            if self.workers > 1 {
                return Err(ConfigError::new(
                    "workers",
                    "a GPU runs one job at a time; ⟨workers⟩ above 1 needs ⟨backend=cpu⟩",
                )
                .into());
            }
            return Ok(vec![first]);
        }
        let mut all = vec![first];
        for _ in 1..self.workers {
            all.push(backend::select(BackendChoice::Cpu, &options)?.0);
        }
        Ok(all)
    }
}

/// At most `n` characters of what a client sent, for an error message.
pub(crate) fn excerpt(text: &str, n: usize) -> String {
    let mut out: String = text.chars().take(n).collect();
    if text.chars().count() > n {
        out.push('…');
    }
    out
}

/// `message` with the server's folder `dir` taken out: a client sees `data.csv`, not where
/// the server keeps it.
pub(crate) fn without_path(message: &str, dir: &std::path::Path) -> String {
    let shown = dir.display().to_string();
    message
        .replace(&format!("{shown}/"), "")
        .replace(&shown, ".")
}

/// How long a shutdown waits for running jobs to reach a check and go back to the queue.
const SHUTDOWN_WAIT: std::time::Duration = std::time::Duration::from_secs(60);

impl ServeArgs {
    /// The address, token and data folder of the flags, checked.
    fn settings(&self) -> Result<(SocketAddr, Option<String>, PathBuf), Error> {
        if self.common.seed.is_some() {
            return Err(
                ConfigError::new("seed", "each job takes its seed from its request").into(),
            );
        }
        let addr = self.listen()?;
        let token = self.token(addr)?;
        for (flag, seconds) in [
            ("header-timeout", self.header_timeout),
            ("body-timeout", self.body_timeout),
        ] {
            if !(seconds.is_finite() && (0.1..=3600.0).contains(&seconds)) {
                return Err(ConfigError::new(
                    flag,
                    format!("must be 0.1 to 3600 s, got {seconds}"),
                )
                .into());
            }
        }
        if self.max_body < 1024 {
            return Err(ConfigError::new(
                "max-body",
                format!("must be at least 1024 bytes, got {}", self.max_body),
            )
            .into());
        }
        let data_dir = self
            .data_dir
            .clone()
            .or_else(|| self.common.out.clone())
            .unwrap_or_else(|| PathBuf::from("psonn-data"));
        Ok((addr, token, data_dir))
    }
}

/// The first line: where the service listens, on what, with how many workers.
fn announce(
    args: &ServeArgs,
    bound: SocketAddr,
    info: &psonn::backend::BackendInfo,
    workers: usize,
    data_dir: &std::path::Path,
) {
    if args.common.json {
        say!(
            "{}",
            serde_json::json!({"listen": format!("http://{bound}"), "backend": info, "workers": workers, "data_dir": data_dir})
        );
    } else {
        say!(
            "psonn serve: listening on http://{bound} ({}, {} worker(s), data in {})",
            info.name,
            workers,
            data_dir.display()
        );
    }
}

/// Runs `psonn serve` until SIGINT or SIGTERM; running jobs then stop at their next check
/// (a train job leaving a checkpoint) and resume at the next start.
pub fn run(args: ServeArgs) -> Result<(), Error> {
    let (addr, token, data_dir) = args.settings()?;
    psonn::report::output::create_dir(&data_dir)?;
    let store = Store::open(&data_dir).map_err(|e| Error::Output {
        path: data_dir.join("psonn.sqlite"),
        source: std::io::Error::other(e),
    })?;
    let backends = args.backends()?;
    // Requests a previous run was checking when it stopped were never accepted.
    let _ = std::fs::remove_dir_all(data_dir.join("incoming"));
    let shared = Arc::new(Shared::new(store, data_dir.clone(), args.keep_finished));
    shared.retain();
    let api = Arc::new(Api {
        shared: shared.clone(),
        backend: backends[0].info(),
        workers: backends.len(),
        limits: Limits {
            body_bytes: args.max_body,
            size: args.max_size,
            iterations: args.max_iterations,
            memory_bytes: args.max_memory,
            cells: args.max_cells,
            queued: args.max_queued,
        },
        token,
        quiet: args.common.quiet,
        body_timeout: std::time::Duration::from_secs_f64(args.body_timeout),
        min_body_rate: args.min_body_rate,
        streams: Default::default(),
        // One body of the largest size read and checked at a time, smaller ones beside it: a
        // check holds its data several times over (docs/service.md, "Floods").
        uploads: UploadBudget::new(args.max_body + args.max_body / 4),
    });
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| psonn::BackendError::Internal(format!("async runtime: {e}")))?;
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind(addr))
        .map_err(|e| ConfigError::new("listen", format!("{addr}: {e}")))?;
    let bound = listener
        .local_addr()
        .map_err(|e| ConfigError::new("listen", format!("{addr}: {e}")))?;
    announce(&args, bound, &backends[0].info(), backends.len(), &data_dir);
    std::thread::scope(|scope| {
        for backend in &backends {
            let shared = &shared;
            scope.spawn(move || worker::work(shared, backend.as_ref()));
        }
        let app = api::router(api);
        let stopping = shared.clone();
        let header_timeout = std::time::Duration::from_secs_f64(args.header_timeout);
        runtime.block_on(http::serve(listener, app, header_timeout, async move {
            shutdown_signal().await;
            stopping.shut_down();
            // Running jobs stop at their next check (a train job within 50 iterations) and go
            // back to the queue; their streams hear it, then end.
            let deadline = tokio::time::Instant::now() + SHUTDOWN_WAIT;
            while !stopping.idle() && tokio::time::Instant::now() < deadline {
                tokio::time::sleep(std::time::Duration::from_millis(20)).await;
            }
            stopping.close_streams();
        }));
        shared.shut_down();
    });
    Ok(())
}

async fn shutdown_signal() {
    let interrupt = tokio::signal::ctrl_c();
    #[cfg(unix)]
    {
        let mut term =
            match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                Ok(t) => t,
                Err(_) => return interrupt.await.unwrap_or_default(),
            };
        tokio::select! {
            _ = interrupt => {}
            _ = term.recv() => {}
        }
    }
    #[cfg(not(unix))]
    {
        let _ = interrupt.await;
    }
}
