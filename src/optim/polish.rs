//! PSO–LM, a memetic swarm: every `every` iterations the `particles` best personal bests (the
//! global best first) take up to `steps` Levenberg–Marquardt epochs on the same E_T, and each
//! polished position that the swarm's own evaluation finds better goes back into the swarm as
//! the particle's position and personal best (Lamarckian), its velocity kept. The swarm explores
//! with no gradient; LM, from several of its best points at once, descends where the swarm has
//! found a basin.
//!
//! The polish runs on the host (f64, one LM per particle, in order), whatever the backend; the
//! swarm stays resident on its backend between polishes. A polish happens when the iteration
//! count reaches a multiple of `every`, and once more when the run ends, so a run resumed from a
//! checkpoint (always saved before a polish) polishes at the same iterations as one never
//! stopped.

use serde::{Deserialize, Serialize};

use super::descent::Descent;
use super::lm::{Lm, LmConfig};
use crate::backend::{Replacement, SwarmState};
use crate::data::Samples;
use crate::error::ConfigError;
use crate::net::MlpLayout;

/// When and how much a PSO–LM run polishes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolishConfig {
    /// Iterations between polishes (`--polish-every`).
    pub every: u32,
    /// Personal bests polished each time, the global best first (`--polish-particles`).
    pub particles: usize,
    /// LM epochs (accepted steps) per polished particle (`--polish-steps`); each polish starts at
    /// LM's initial μ and follows its schedule (÷10 after an accepted step, ×10 after a refused
    /// one, up to its ceiling).
    pub steps: u32,
}

impl PolishConfig {
    /// The defaults for a fit of a static error (the paper's E_T, a NARX one-step fit;
    /// `simulation = false`) or of a simulation error.
    ///
    /// Static: twenty polishes over the paper's 5,000 iterations (the last at the end), the five
    /// best particles, 250 epochs each (at most 25,000 LM epochs, five LM-NN runs' budget), no
    /// gradient threshold. Frequent short polishes of several basins between which the swarm
    /// moves on from the polished points: on the paper's data they end below LM-NN in 10 of 10
    /// and 9 of 10 seeds, where one long polish of the swarm's final best, or two particles every
    /// 1,000 iterations, land on either side of it (docs/baselines.md). Trainlm's 10⁻⁷ a sample
    /// halts a polish on the floor of the valley the swarm's basins lie in while LM still
    /// descends it (a polish halted there at E_T 1.5·10⁻⁴ goes on to 5·10⁻⁵ without the test).
    ///
    /// Simulation: five polishes' worth (one every 1,000 iterations and at the end) of the two
    /// best particles, 500 epochs each, LM's own gradient threshold. More polishing fits the
    /// estimation record's free run deeper and the test record's worse: the static defaults
    /// on the cascaded tanks' NARX fit gave 0.65–1.32 V against 0.34–0.83 V (docs/baselines.md).
    pub fn defaults(simulation: bool) -> Self {
        if simulation {
            Self {
                every: 1000,
                particles: 2,
                steps: 500,
            }
        } else {
            Self {
                every: 250,
                particles: 5,
                steps: 250,
            }
        }
    }

    /// The polishes' gradient threshold (LM's `min_gradient`) unless one is given: none for a
    /// static error, LM-NN's for a simulation error (see [`PolishConfig::defaults`]).
    pub fn default_min_gradient(simulation: bool) -> f64 {
        if simulation {
            LmConfig::default().min_gradient
        } else {
            0.0
        }
    }

    /// Checks every value against a swarm of `swarm` particles.
    pub fn validate(&self, swarm: usize) -> Result<(), ConfigError> {
        if self.every == 0 {
            return Err(ConfigError::new(
                "polish-every",
                "must be a positive number of iterations",
            ));
        }
        if self.particles == 0 || self.particles > swarm {
            return Err(ConfigError::new(
                "polish-particles",
                format!(
                    "must be between 1 and the swarm's {swarm} particles, got {}",
                    self.particles
                ),
            ));
        }
        if self.steps == 0 {
            return Err(ConfigError::new(
                "polish-steps",
                "must be a positive number of LM epochs",
            ));
        }
        Ok(())
    }
}

/// The indices of the `m` best personal bests, best first, in the swarm's (fitness, index)
/// order (NaN last).
pub fn best_particles(state: &SwarmState, m: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..state.pbest_fitness.len()).collect();
    order.sort_by(|&a, &b| {
        let (fa, fb) = (state.pbest_fitness[a], state.pbest_fitness[b]);
        fa.is_nan()
            .cmp(&fb.is_nan())
            .then(fa.partial_cmp(&fb).unwrap_or(std::cmp::Ordering::Equal))
            .then(a.cmp(&b))
    });
    order.truncate(m);
    order
}

/// LM from each of the `cfg.particles` best personal bests of `state`: the polished positions
/// (fitness not yet known: the swarm's backend evaluates them) and the E_T evaluations spent.
pub fn polish(
    layout: &MlpLayout,
    train: &Samples,
    state: &SwarmState,
    cfg: &PolishConfig,
    lm: &LmConfig,
) -> (Vec<Replacement>, u64) {
    polish_with(state, cfg, layout.params(), |start| {
        Box::new(Lm::new(layout, train, start, lm))
    })
}

/// As [`polish`], each particle's LM made by `lm_from` from its position (so the polish can
/// descend another objective of the same parameters: the simulation error).
pub fn polish_with<'a>(
    state: &SwarmState,
    cfg: &PolishConfig,
    dims: usize,
    lm_from: impl Fn(&[f32]) -> Box<dyn Descent + 'a>,
) -> (Vec<Replacement>, u64) {
    let mut evaluations = 0;
    let polished = best_particles(state, cfg.particles)
        .into_iter()
        .map(|i| {
            let start = &state.pbest_positions[i * dims..(i + 1) * dims];
            let mut descent = lm_from(start);
            for _ in 0..cfg.steps {
                if descent.epoch().halt.is_some() {
                    break;
                }
            }
            evaluations += descent.evaluations();
            Replacement {
                index: i,
                position: descent.weights(),
                fitness: f64::NAN,
            }
        })
        .collect();
    (polished, evaluations)
}

/// Of the `polished` positions with their `fitness` as the swarm evaluates them, the ones
/// better than the particle's personal best: a polish never makes a particle worse.
pub fn improvements(
    state: &SwarmState,
    polished: Vec<Replacement>,
    fitness: &[f32],
) -> Vec<Replacement> {
    polished
        .into_iter()
        .zip(fitness)
        .filter(|(r, &f)| f64::from(f) < state.pbest_fitness[r.index])
        .map(|(r, &f)| Replacement {
            fitness: f64::from(f),
            ..r
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(fitness: &[f64]) -> SwarmState {
        SwarmState {
            iteration: 0,
            positions: vec![0.0; fitness.len()],
            velocities: vec![0.0; fitness.len()],
            pbest_positions: vec![0.0; fitness.len()],
            pbest_fitness: fitness.to_vec(),
            gbest_index: 0,
            gbest_fitness: 0.0,
            links: 0,
            exemplars: Vec::new(),
            stalls: Vec::new(),
        }
    }

    #[test]
    fn the_best_particles_come_in_the_swarms_order_ties_to_the_lower_index_nan_last() {
        let s = state(&[0.5, f64::NAN, 0.1, 0.5, 0.2]);
        assert_eq!(best_particles(&s, 4), [2, 4, 0, 3]);
        assert_eq!(best_particles(&s, 9), [2, 4, 0, 3, 1]);
    }

    #[test]
    fn only_a_polish_that_lowers_a_personal_best_is_kept() {
        let s = state(&[0.5, f64::from(0.3f32)]);
        let polished = vec![
            Replacement {
                index: 0,
                position: vec![1.0],
                fitness: f64::NAN,
            },
            Replacement {
                index: 1,
                position: vec![2.0],
                fitness: f64::NAN,
            },
        ];
        let kept = improvements(&s, polished, &[0.4, 0.3]);
        assert_eq!(kept.len(), 1);
        assert_eq!((kept[0].index, kept[0].fitness), (0, f64::from(0.4f32)));
    }

    #[test]
    fn polish_settings_are_checked_against_the_swarm() {
        let ok = PolishConfig::defaults(false);
        assert!(ok.validate(45).is_ok());
        for (bad, flag) in [
            (
                PolishConfig {
                    every: 0,
                    ..ok.clone()
                },
                "polish-every",
            ),
            (
                PolishConfig {
                    particles: 46,
                    ..ok.clone()
                },
                "polish-particles",
            ),
            (
                PolishConfig {
                    particles: 0,
                    ..ok.clone()
                },
                "polish-particles",
            ),
            (
                PolishConfig {
                    steps: 0,
                    ..ok.clone()
                },
                "polish-steps",
            ),
        ] {
            let e = bad.validate(45).unwrap_err();
            assert_eq!(e.field, flag, "{e}");
        }
    }
}
