//! The optimisers: particle swarm (eqs. 1–2) and back-propagation (generalised delta rule).

pub mod bp;
pub mod pso;

pub use bp::{BpConfig, BpMode};
pub use pso::{InertiaConfig, PsoConfig, TopologyConfig};
