//! The kind of model a training fits: a feed-forward network (static, or NARX with lags), a
//! NARX network beside a linear path, or a neural state-space model. The `--model` word of the
//! CLI, of sweep plans and of service requests is parsed here once, with the structure flags
//! that belong to it; the job, its defaults, its `model.json` and its report read the kind.

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::identification::narx::Lags;
use crate::identification::state_space::StateSpaceSpec;

/// The `--model` word.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ModelName {
    /// `net`: a feed-forward network of `--layers`.
    #[default]
    #[serde(rename = "net")]
    Net,
    /// `narx-linear`: a NARX network beside a linear path.
    #[serde(rename = "narx-linear")]
    NarxLinear,
    /// `ss`: a neural state-space model.
    #[serde(rename = "ss")]
    StateSpace,
}

impl ModelName {
    /// Every word, in the order the messages list them.
    pub const ALL: [ModelName; 3] = [Self::Net, Self::NarxLinear, Self::StateSpace];

    /// The word as typed.
    pub fn word(self) -> &'static str {
        match self {
            Self::Net => "net",
            Self::NarxLinear => "narx-linear",
            Self::StateSpace => "ss",
        }
    }

    /// Parses `net`, `narx-linear` or `ss`.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        Self::ALL
            .into_iter()
            .find(|m| m.word() == text)
            .ok_or_else(|| {
                ConfigError::new(
                    "model",
                    format!("expected net, narx-linear or ss, got '{text}'"),
                )
            })
    }

    /// The swarm's initial spread without `--init-range`: around a state-space model's
    /// realisation a small one ([`StateSpaceSpec::DEFAULT_SPREAD`]), the paper's ±1 otherwise.
    pub fn default_init_range(self) -> (f32, f32) {
        match self {
            Self::StateSpace => (
                -StateSpaceSpec::DEFAULT_SPREAD,
                StateSpaceSpec::DEFAULT_SPREAD,
            ),
            Self::Net | Self::NarxLinear => (-1.0, 1.0),
        }
    }

    /// The fit without `--fit`: a state-space model is scored by its simulation error, a
    /// network by its one-step error.
    pub fn default_fit(self) -> &'static str {
        match self {
            Self::StateSpace => "simulation",
            Self::Net | Self::NarxLinear => "one-step",
        }
    }

    /// The kind with its structure: a state-space model's states default to the ARX
    /// realisation's (outputs × the lags' N) and its f and g to
    /// [`StateSpaceSpec::DEFAULT_HIDDEN`] neurons; `states` and `hidden` belong to `ss` alone,
    /// and a state-space model is of a time series (it needs `lags`).
    pub fn kind(
        self,
        (states, hidden): (Option<usize>, Option<usize>),
        lags: Option<&Lags>,
        outputs: usize,
    ) -> Result<ModelKind, ConfigError> {
        match self {
            Self::Net | Self::NarxLinear => {
                for (flag, given) in [("states", states.is_some()), ("hidden", hidden.is_some())] {
                    if given {
                        return Err(ConfigError::new(flag, "is a setting of ⟨model=ss⟩"));
                    }
                }
                Ok(if self == Self::Net {
                    ModelKind::Net
                } else {
                    ModelKind::NarxLinear
                })
            }
            Self::StateSpace => {
                let Some(lags) = lags else {
                    return Err(ConfigError::new(
                        "model",
                        "a state-space model is of a time series: give ⟨lags=N,N⟩",
                    ));
                };
                Ok(ModelKind::StateSpace(StateSpaceSpec {
                    states: states.unwrap_or(outputs * lags.inputs),
                    hidden: hidden.unwrap_or(StateSpaceSpec::DEFAULT_HIDDEN),
                }))
            }
        }
    }
}

/// What a training fits.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ModelKind {
    /// The network of the job's layers (NARX when the job has lags).
    #[default]
    Net,
    /// A NARX network beside a linear path, ŷ = Σ s·φ + network(φ), started at the
    /// least-squares ARX model with the network's output at zero.
    NarxLinear,
    /// A neural state-space model of this structure; the job's lags are its encoder's and its
    /// layers are unused.
    StateSpace(StateSpaceSpec),
}

impl ModelKind {
    /// The `--model` word of this kind.
    pub fn name(self) -> ModelName {
        match self {
            Self::Net => ModelName::Net,
            Self::NarxLinear => ModelName::NarxLinear,
            Self::StateSpace(_) => ModelName::StateSpace,
        }
    }

    /// A state-space model's structure.
    pub fn state_space(self) -> Option<StateSpaceSpec> {
        match self {
            Self::StateSpace(spec) => Some(spec),
            Self::Net | Self::NarxLinear => None,
        }
    }

    /// True for the NARX network beside a linear path.
    pub fn has_linear_path(self) -> bool {
        self == Self::NarxLinear
    }

    /// The kind a `model.json` records (its `state_space` and `linear_path` fields).
    pub fn from_record(state_space: Option<StateSpaceSpec>, linear_path: bool) -> Self {
        match (state_space, linear_path) {
            (Some(spec), _) => Self::StateSpace(spec),
            (None, true) => Self::NarxLinear,
            (None, false) => Self::Net,
        }
    }

    /// The swarm's initial spread without `--init-range` ([`ModelName::default_init_range`]).
    pub fn default_init_range(self) -> (f32, f32) {
        self.name().default_init_range()
    }

    /// The fit without `--fit` ([`ModelName::default_fit`]).
    pub fn default_fit(self) -> &'static str {
        self.name().default_fit()
    }

    /// How the report names the fitted model.
    pub fn noun(self) -> &'static str {
        match self {
            Self::Net => "network",
            Self::NarxLinear => "ARX + network",
            Self::StateSpace(_) => "state-space model",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_word_parses_to_its_name_and_back() {
        for name in ModelName::ALL {
            assert_eq!(ModelName::parse(name.word()).unwrap(), name);
        }
        let e = ModelName::parse("lstm").unwrap_err();
        assert_eq!(e.field, "model");
        assert!(e.reason.contains("got 'lstm'"), "{}", e.reason);
    }

    #[test]
    fn a_state_space_model_defaults_to_the_arx_realisations_states() {
        let lags = Lags::parse("3,3").unwrap();
        let kind = ModelName::StateSpace
            .kind((None, None), Some(&lags), 2)
            .unwrap();
        assert_eq!(
            kind,
            ModelKind::StateSpace(StateSpaceSpec {
                states: 6,
                hidden: StateSpaceSpec::DEFAULT_HIDDEN
            })
        );
        assert_eq!(kind.name(), ModelName::StateSpace);
    }

    #[test]
    fn structure_flags_of_a_state_space_model_are_refused_for_a_network() {
        let e = ModelName::Net.kind((None, Some(5)), None, 1).unwrap_err();
        assert_eq!(e.field, "hidden");
        let e = ModelName::StateSpace
            .kind((None, None), None, 1)
            .unwrap_err();
        assert!(e.to_string().contains("give --lags N,N"), "{e}");
    }

    #[test]
    fn the_recorded_fields_give_back_the_kind() {
        for kind in [
            ModelKind::Net,
            ModelKind::NarxLinear,
            ModelKind::StateSpace(StateSpaceSpec {
                states: 3,
                hidden: 4,
            }),
        ] {
            assert_eq!(
                ModelKind::from_record(kind.state_space(), kind.has_linear_path()),
                kind
            );
        }
    }
}
