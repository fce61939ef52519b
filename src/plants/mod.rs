//! Simulated plants standing in for the papers' rigs (equations and parameters: `docs/plants.md`).
//!
//! * [`hydraulic`]: the ARTISAN electro-hydraulic robot in RP mode (elevation θ2, reach L2), with
//!   its valves and actuators, the reference trajectories and the closed-loop recordings that
//!   produce the identification data sets;
//! * [`scara`]: the SCARA arm with DC servo motors whose PID gains the first case study tunes;
//! * [`press`]: the servo crank press with its motions and its cascade (CasFF) controllers;
//! * [`rk4`]: the integrator they share.

pub mod hydraulic;
pub mod press;
pub mod rk4;
pub mod scara;
