//! CLPSO-NN: the comprehensive learning particle swarm optimiser (Liang, Qin, Suganthan &
//! Baskar 2006) over the weights. Each dimension of a particle learns from the personal best
//! of its own exemplar, chosen by tournament with a learning probability that grows along the
//! swarm and drawn again after `--velocity comprehensive:GAP` iterations without progress, so
//! large swarms keep their diversity on multimodal errors. The rule itself is the engine's
//! (`psonn_fallback::swarm::exemplars`, `shaders/pso_bests.wgsl`), on both backends.

use super::{MethodSpec, Solver, SwarmRule};
use crate::optim::VelocityRule;

pub(super) const SPEC: MethodSpec = MethodSpec {
    name: "clpso",
    label: "CLPSO-NN",
    solver: Solver::Swarm { polished: false },
    rule: Some(SwarmRule {
        velocity: "comprehensive",
        holds: |rule| matches!(rule, VelocityRule::Comprehensive { .. }),
    }),
};
