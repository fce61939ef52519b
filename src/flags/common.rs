//! Flags every command takes.

use std::path::PathBuf;

use clap::Args;

use crate::backend::gpu::EvalShape;
use crate::backend::{self, Backend, BackendChoice, BackendOptions};
use crate::Error;

/// `--out`, `--json`, `--quiet`, `--seed`, `--backend`, `--adapter`, `--gpu-kernel`,
/// `--threads`.
#[derive(Args, Debug, Clone)]
pub struct CommonArgs {
    /// The results folder.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// No progress bar and no report lines.
    #[arg(long, short)]
    pub quiet: bool,
    /// Seed of every random number (same seed, same run, whatever the thread count); the
    /// default is 1, for `simulate` the built-in data's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Where swarms run: auto (a GPU if one exists, else the CPU), cpu or gpu.
    #[arg(long, default_value = "auto", value_name = "auto|cpu|gpu")]
    pub backend: String,
    /// With a GPU backend: only adapters whose name contains this.
    #[arg(long, value_name = "SUBSTRING")]
    pub adapter: Option<String>,
    /// With a GPU backend: the network evaluation's kernel shape (auto: by size; the results are
    /// the same bits in every shape, only the speed differs).
    #[arg(
        long,
        default_value = "auto",
        value_name = "auto|workgroup|thread|split|wide"
    )]
    pub gpu_kernel: String,
    /// CPU threads (0 = every core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
}

impl CommonArgs {
    /// The seed, or `default`.
    pub fn seed_or(&self, default: u64) -> u64 {
        self.seed.unwrap_or(default)
    }

    /// The results folder, or `default` under the working directory.
    pub fn out_dir(&self, default: &str) -> PathBuf {
        self.out.clone().unwrap_or_else(|| PathBuf::from(default))
    }

    /// The backend the flags ask for, and the notice of a fallback (a GPU asked for by `auto`
    /// that is not there) for the caller to show.
    pub fn select_backend(&self) -> Result<(Box<dyn Backend>, Option<String>), Error> {
        let choice = BackendChoice::parse(&self.backend)?;
        let options = self.backend_options(self.threads)?;
        Ok(backend::select(choice, &options)?)
    }

    /// The backend options of the flags, with `threads` CPU threads.
    pub fn backend_options(&self, threads: usize) -> Result<BackendOptions, Error> {
        Ok(BackendOptions {
            threads,
            adapter: self.adapter.clone(),
            gpu_kernel: EvalShape::parse(&self.gpu_kernel)?,
        })
    }
}
