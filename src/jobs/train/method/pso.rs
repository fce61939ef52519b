//! PSO-NN: the paper's method, a swarm over the weights with any of psonn's velocity rules.

use super::{MethodSpec, Solver};

pub(super) const SPEC: MethodSpec = MethodSpec {
    name: "pso",
    label: "PSO-NN",
    solver: Solver::Swarm { polished: false },
    rule: None,
};
