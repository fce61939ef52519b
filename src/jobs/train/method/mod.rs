//! The training methods as a registry: each method is one file holding its [`MethodSpec`] —
//! its names, the solver it runs (a swarm through the run driver, PSO–LM's polished swarm, or a
//! gradient descent from the initial swarm's best particle) and, for a swarm method, the
//! velocity rule its swarm flies — and one line of [`REGISTRY`]. The train job asks a method
//! what it runs; nothing matches on a list of methods.

mod bp;
mod clpso;
mod lm;
mod pso;
mod pso_lm;

use serde::{Serialize, Serializer};

use crate::error::ConfigError;
use crate::optim::VelocityRule;

/// Every method, in the order `--method`'s parse error lists them.
const REGISTRY: [&MethodSpec; 5] = [
    &pso::SPEC,
    &bp::SPEC,
    &lm::SPEC,
    &pso_lm::SPEC,
    &clpso::SPEC,
];

/// What a method runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Solver {
    /// A swarm run to the end through the run driver (checkpoints, resume, time slices).
    Swarm {
        /// Its best particles are polished by LM every so often (PSO–LM, memetic).
        polished: bool,
    },
    /// A gradient method from the initial swarm's best particle, so that it starts from the
    /// same weights as the swarm (the paper's protocol).
    Descent(Gradient),
}

/// The gradient methods.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Gradient {
    /// Back-propagation (`--lr`, `--momentum`, `--bp-step`).
    Bp,
    /// Levenberg–Marquardt (`--mu` and its schedule).
    Lm,
}

/// The velocity rule a swarm method flies: the `--velocity` word it takes where none is
/// given, and which rules are that rule.
#[derive(Clone, Copy, Debug)]
pub struct SwarmRule {
    /// The `--velocity` word (its default settings).
    pub velocity: &'static str,
    /// True for the rules this method runs.
    pub holds: fn(&VelocityRule) -> bool,
}

/// One training method.
#[derive(Debug)]
pub struct MethodSpec {
    /// The `--method` word.
    pub name: &'static str,
    /// The label of reports and plots (the paper's PSO-NN, BP-NN, …).
    pub label: &'static str,
    /// What it runs.
    pub solver: Solver,
    /// A swarm method's own velocity rule (`None`: any of psonn's).
    pub rule: Option<SwarmRule>,
}

/// A training method: a handle on its [`MethodSpec`] in the registry.
#[derive(Clone, Copy, Debug)]
pub struct Method(&'static MethodSpec);

impl PartialEq for Method {
    fn eq(&self, other: &Self) -> bool {
        self.0.name == other.0.name
    }
}

impl Eq for Method {}

impl Serialize for Method {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.0.name)
    }
}

impl Method {
    /// Particle swarm optimisation of the weights (PSO-NN).
    pub const PSO: Method = Method(&pso::SPEC);
    /// Back-propagation (BP-NN) from the initial swarm's best particle.
    pub const BP: Method = Method(&bp::SPEC);
    /// Levenberg–Marquardt (LM-NN) from the initial swarm's best particle.
    pub const LM: Method = Method(&lm::SPEC);
    /// PSO whose best particles are polished by LM every so often (PSO–LM).
    pub const PSO_LM: Method = Method(&pso_lm::SPEC);

    /// Every method of the registry.
    pub fn all() -> impl Iterator<Item = Method> {
        REGISTRY.into_iter().map(Method)
    }

    /// The method named `text`.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        Self::all().find(|m| m.name() == text).ok_or_else(|| {
            let names: Vec<&str> = Self::all().map(|m| m.name()).collect();
            ConfigError::new(
                "method",
                format!("expected one of {}, got '{text}'", names.join(", ")),
            )
        })
    }

    /// Its `--method` word.
    pub fn name(self) -> &'static str {
        self.0.name
    }

    /// The paper's label (PSO-NN, BP-NN, LM-NN, PSO-LM-NN, …).
    pub fn label(self) -> &'static str {
        self.0.label
    }

    /// What it runs.
    pub fn solver(self) -> Solver {
        self.0.solver
    }

    /// The gradient method it runs, if it is one.
    pub fn gradient(self) -> Option<Gradient> {
        match self.0.solver {
            Solver::Descent(d) => Some(d),
            Solver::Swarm { .. } => None,
        }
    }

    /// True for the gradient baselines, which start from the initial swarm's best particle.
    pub fn is_gradient(self) -> bool {
        self.gradient().is_some()
    }

    /// True for the methods that run a swarm to the end (checkpoints, resume, time slices).
    pub fn is_swarm(self) -> bool {
        !self.is_gradient()
    }

    /// True for a swarm whose best particles LM polishes (PSO–LM).
    pub fn polishes(self) -> bool {
        self.0.solver == Solver::Swarm { polished: true }
    }

    /// True for a swarm alone: no polish, so several can share a device batch and a linear
    /// path beside the network is fitted with the rest.
    pub fn is_plain_swarm(self) -> bool {
        self.0.solver == Solver::Swarm { polished: false }
    }

    /// The `--velocity` word of the method's own rule, where it has one.
    pub fn velocity(self) -> Option<&'static str> {
        self.0.rule.map(|r| r.velocity)
    }

    /// Refuses a swarm rule that is not the method's own.
    pub fn check_rule(self, rule: &VelocityRule) -> Result<(), ConfigError> {
        match self.0.rule {
            Some(own) if !(own.holds)(rule) => Err(ConfigError::new(
                "velocity",
                format!(
                    "⟨method={}⟩ flies ⟨velocity={}⟩ (its settings, or leave ⟨velocity⟩ out)",
                    self.0.name, own.velocity
                ),
            )),
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_method_is_found_by_its_name_and_names_are_unique() {
        for m in Method::all() {
            assert_eq!(Method::parse(m.name()).unwrap(), m);
        }
        let mut names: Vec<_> = Method::all().map(|m| m.name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), REGISTRY.len());
    }

    #[test]
    fn an_unknown_method_is_refused_with_every_name() {
        let e = Method::parse("adam").unwrap_err();
        assert_eq!(e.field, "method");
        for m in Method::all() {
            assert!(e.reason.contains(m.name()), "{}", e.reason);
        }
    }
}
