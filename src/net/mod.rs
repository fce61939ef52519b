//! The feed-forward network: its layout (eqs. 3–4), parsing and validation.

pub use psonn_fallback::{MlpLayout, Numerics, OutputActivation};

use crate::error::ConfigError;

/// Largest layer width psonn accepts.
pub const MAX_WIDTH: usize = 4096;
/// Most layers (input and output included).
pub const MAX_LAYERS: usize = 16;
/// Most parameters per network.
pub const MAX_PARAMS: usize = 1 << 22;

/// Parses a layer list such as `2,20,2`.
pub fn parse_layers(text: &str) -> Result<Vec<usize>, ConfigError> {
    text.split(',')
        .map(|s| {
            s.trim().parse::<usize>().map_err(|_| {
                ConfigError::new(
                    "layers",
                    format!("'{text}' is not a comma-separated list of sizes such as 2,20,2"),
                )
            })
        })
        .collect()
}

/// A validated layout: every size in 1..=MAX_WIDTH, 2..=MAX_LAYERS layers, gain in (0, 100].
pub fn layout(
    layers: &[usize],
    gain: f32,
    output: OutputActivation,
) -> Result<MlpLayout, ConfigError> {
    if layers.len() < 2 || layers.len() > MAX_LAYERS {
        return Err(ConfigError::new(
            "layers",
            format!(
                "needs 2 to {MAX_LAYERS} layers (inputs, hidden…, outputs), got {}",
                layers.len()
            ),
        ));
    }
    if let Some(bad) = layers.iter().find(|&&n| n == 0 || n > MAX_WIDTH) {
        return Err(ConfigError::new(
            "layers",
            format!("layer sizes must be 1 to {MAX_WIDTH}, got {bad}"),
        ));
    }
    if !(gain.is_finite() && gain > 0.0 && gain <= 100.0) {
        return Err(ConfigError::new(
            "gain",
            format!("the sigmoid gain λ must be in (0, 100], got {gain}"),
        ));
    }
    let net = MlpLayout {
        layers: layers.to_vec(),
        gain,
        output,
        numerics: Numerics::Exact,
    };
    if net.params() > MAX_PARAMS {
        return Err(ConfigError::new(
            "layers",
            format!(
                "{} parameters per network is more than the {MAX_PARAMS} allowed",
                net.params()
            ),
        ));
    }
    Ok(net)
}

/// The name of the default numerics, for files written before the field existed (serde default).
pub fn default_numerics_name() -> String {
    Numerics::Exact.name().to_string()
}

/// Parses `exact` or `fast` (the arithmetic of the evaluation, see [`Numerics`]).
pub fn parse_numerics(text: &str) -> Result<Numerics, ConfigError> {
    match text {
        "exact" => Ok(Numerics::Exact),
        "fast" => Ok(Numerics::Fast),
        other => Err(ConfigError::new(
            "numerics",
            format!("expected exact or fast, got '{other}'"),
        )),
    }
}

/// Parses `linear` or `sigmoid`.
pub fn parse_output_activation(text: &str) -> Result<OutputActivation, ConfigError> {
    match text {
        "linear" => Ok(OutputActivation::Linear),
        "sigmoid" => Ok(OutputActivation::Sigmoid),
        other => Err(ConfigError::new(
            "output-activation",
            format!("expected linear or sigmoid, got '{other}'"),
        )),
    }
}

/// The name of an output activation, as parsed.
pub fn output_activation_name(a: OutputActivation) -> &'static str {
    match a {
        OutputActivation::Linear => "linear",
        OutputActivation::Sigmoid => "sigmoid",
    }
}
