//! LM-NN: Levenberg–Marquardt from the initial swarm's best particle (on the one-step or the
//! simulation error).

use super::{Gradient, MethodSpec, Solver};

pub(super) const SPEC: MethodSpec = MethodSpec {
    name: "lm",
    label: "LM-NN",
    solver: Solver::Descent(Gradient::Lm),
    rule: None,
};
