//! # psonn: particle-swarm training of feed-forward networks
//!
//! psonn trains a feed-forward network (for example the 2-20-2 net that identifies an
//! electro-hydraulic robot in Daş, Dülger & Kapucu 2011) by particle swarm optimisation (PSO-NN)
//! or by back-propagation (BP-NN) from the same initial weights.
//!
//! A tour:
//! * [`net`]: the network layout and the order of its parameters in a particle (eqs. 3–4);
//! * [`data`]: CSV tables, the built-in data sets, normalisation (eq. 8), the split;
//! * [`plants`]: the simulated ARTISAN robot that records them;
//! * [`optim`]: PSO (eqs. 1–2) and BP configurations; [`metrics`]: E_T (eqs. 5–6), MSE, CR;
//! * [`backend`]: the seam. A [`backend::Backend`] holds a whole swarm resident and runs k
//!   iterations at a time; the CPU backend is `psonn-fallback`, the twin of every shader;
//! * [`train`]: the train job shared by the CLI and the service; [`model`]: `model.json`.
//!
//! ```
//! use psonn::backend::{cpu::CpuBackend, Backend};
//! use psonn::data::builtin::Builtin;
//! use psonn::train::{Method, TrainJob};
//! # fn main() -> Result<(), psonn::Error> {
//! let mut job = TrainJob::paper(Builtin::Arbitrary, Method::Pso, 7);
//! job.pso.iterations = 20;
//! let backend = CpuBackend::new(1)?;
//! let result = job.run(&backend, &mut |_| {})?;
//! assert!(result.summary.final_e_t <= result.convergence[0]);
//! # Ok(()) }
//! ```

pub mod backend;
pub mod bench;
pub mod checkpoint;
pub mod control;
pub mod data;
pub mod error;
pub mod metrics;
pub mod model;
pub mod narx;
pub mod net;
pub mod optim;
pub mod output;
pub mod plants;
pub mod plot;
pub mod reproduce;
pub mod stop;
pub mod sweep;
pub mod train;
pub mod tune;
pub mod tune_press;

pub use error::{BackendError, CheckpointError, ConfigError, DataError, Error, ModelError};
