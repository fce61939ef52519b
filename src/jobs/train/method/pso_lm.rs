//! PSO–LM: a swarm whose best particles are polished by Levenberg–Marquardt every so often
//! (memetic; `crate::optim::polish`).

use super::{MethodSpec, Solver};

pub(super) const SPEC: MethodSpec = MethodSpec {
    name: "pso-lm",
    label: "PSO-LM-NN",
    solver: Solver::Swarm { polished: true },
    rule: None,
};
