//! Simulated plants standing in for the papers' rigs (`../shared/design/plants.md`).
//!
//! * [`artisan`]: the ARTISAN electro-hydraulic robot in RP mode (elevation θ2, reach L2), with
//!   [`hydraulics`] for its valves and actuators, [`trajectory`] for the references and
//!   [`recording`] for the closed-loop runs that produce the identification data sets.

pub mod artisan;
pub mod casff;
pub mod hydraulics;
pub mod press;
pub mod press_motion;
pub mod recording;
pub mod rk4;
pub mod scara;
pub mod trajectory;
