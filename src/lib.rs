//! # psonn: particle-swarm training of feed-forward networks
//!
//! psonn trains a feed-forward network (for example the 2-20-2 net that identifies an
//! electro-hydraulic robot in Daş, Dülger & Kapucu 2011) by particle swarm optimisation (PSO-NN),
//! by back-propagation (BP-NN) or Levenberg–Marquardt (LM-NN) from the same initial weights, and
//! identifies dynamic models of measured records (NARX networks, neural state-space models, ARX
//! and output-error baselines), choosing among them by blocked cross-validation
//! ([`jobs::identify`]).
//!
//! A tour, one folder a concept:
//! * [`net`]: the network layout and the order of its parameters in a particle (eqs. 3–4);
//! * [`data`]: CSV tables, normalisation (eq. 8), the split;
//! * [`plants`]: the simulated plants (the hydraulic robot, whose recordings are the built-in
//!   data sets, the SCARA arm, the servo press);
//! * [`backend`]: the seam. A [`backend::Backend`] holds swarms resident on an
//!   [`backend::Objective`] and runs k iterations at a time; the CPU backend is `psonn-fallback`,
//!   the twin of every shader, and the GPU backend runs the WGSL kernels;
//! * [`optim`]: PSO (eqs. 1–2) and BP configurations, the run driver every swarm goes through
//!   ([`optim::Driver`]), checkpoints and the stop signal;
//! * [`identification`]: the saved model, E_T (eqs. 5–6), MSE, CR, NARX models and ARX;
//! * [`jobs`]: training, identification, sweeps and the bench, shared by the CLI and the service;
//! * [`studies`]: the papers' studies (the reproduction, the controller, SCARA and press tuning);
//! * [`report`]: atomic output files and plots.
//!
//! ```
//! use psonn::backend::{cpu::CpuBackend, Backend};
//! use psonn::plants::hydraulic::datasets::Builtin;
//! use psonn::jobs::train::{Method, TrainJob};
//! # fn main() -> Result<(), psonn::Error> {
//! let mut job = TrainJob::paper(Builtin::Arbitrary, Method::PSO, 7);
//! job.pso.iterations = 20;
//! let backend = CpuBackend::new(1)?;
//! let result = job.run(&backend, &mut |_| {})?;
//! assert!(result.summary.final_e_t <= result.convergence[0]);
//! # Ok(()) }
//! ```

pub mod backend;
pub mod data;
pub mod error;
pub mod flags;
pub mod identification;
pub mod jobs;
pub mod net;
pub mod optim;
pub mod plants;
pub mod report;
pub mod studies;
pub mod vocabulary;

pub use error::{BackendError, CheckpointError, ConfigError, DataError, Error, ModelError};
