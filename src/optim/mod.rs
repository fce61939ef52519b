//! The optimisers: particle swarm (eqs. 1–2) and the gradient baselines, back-propagation
//! (generalised delta rule) and Levenberg–Marquardt, all solvers of one seam
//! (`solver`) run by one executor (`driver`).

pub mod backprop;
pub mod bp;
pub mod checkpoint;
pub mod descent;
pub mod driver;
pub mod early_stop;
pub mod lm;
pub mod lm_sim;
pub mod lm_ss;
pub mod outcome;
pub mod polish;
pub mod pso;
pub mod solver;
pub mod stop;

pub use bp::{BpConfig, BpMode, BpStep};
pub use descent::{Descent, Halt};
pub use driver::{Driver, Observer, Progress, Schedule};
pub use early_stop::EarlyStopping;
pub use lm::LmConfig;
pub use outcome::{Outcome, Pause};
pub use polish::PolishConfig;
pub use pso::{PsoConfig, TopologyConfig, VelocityRule, WallsConfig};
pub use solver::{Solver, Termination};
