//! BP-NN: back-propagation from the initial swarm's best particle (the paper's baseline).

use super::{Gradient, MethodSpec, Solver};

pub(super) const SPEC: MethodSpec = MethodSpec {
    name: "bp",
    label: "BP-NN",
    solver: Solver::Descent(Gradient::Bp),
    rule: None,
};
