//! The optimisers: particle swarm (eqs. 1–2) and back-propagation (generalised delta rule).

pub mod bp;
pub mod checkpoint;
pub mod driver;
pub mod pso;
pub mod stop;

pub use bp::{BpConfig, BpMode};
pub use driver::{Driver, Ended, Observer, Progress, Schedule};
pub use pso::{InertiaConfig, PsoConfig, TopologyConfig};
