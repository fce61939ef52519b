//! Identification on top of the networks: the saved model, error metrics (E_T, MSE, CR) and
//! time-series (NARX) models with their ARX baseline, fitted on one-step or simulation error.

pub mod ensemble;
pub mod metrics;
pub mod model;
pub mod model_kind;
pub mod narx;
pub mod saturation;
pub mod simulation;
pub mod state_space;
