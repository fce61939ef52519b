//! The feed-forward network's shape and the order of its parameters in a particle.

/// Activation of the output layer. The paper gives eq. (4), a linear output d = Σ w·f − θ, and
/// also mentions sigmoid outputs; both are offered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputActivation {
    /// d = Σ w·f − θ (eq. 4).
    Linear,
    /// d = 1/(1 + e^(−λ(Σ w·f − θ))), as the hidden layers.
    Sigmoid,
}

/// The arithmetic of a network evaluation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Numerics {
    /// Every product rounded before it is added (docs/numerics.md, "The arithmetic"): the CPU
    /// backend and lavapipe agree bit for bit, real GPUs within the stated bound. The default
    /// and the reference.
    #[default]
    Exact,
    /// Each a·b + c of the evaluation fused into one FMA: fewer instructions and one rounding
    /// fewer (faster on the CPU, about as accurate), deterministic on every CPU and thread
    /// count, but the GPU backend only agrees within the stated bound, never bit for bit.
    Fast,
}

impl Numerics {
    /// The name used by the CLI and in files.
    pub fn name(self) -> &'static str {
        match self {
            Numerics::Exact => "exact",
            Numerics::Fast => "fast",
        }
    }
}

/// A fully connected network: `layers[0]` inputs, `layers[last]` outputs, sigmoid hidden layers
/// with gain λ (eq. 3).
///
/// A particle is the flat vector of all parameters, layer by layer from the input side; within a
/// layer neuron by neuron; for each neuron its incoming weights in input order, then its
/// threshold θ. A 2-20-2 net has 20·(2+1) + 2·(20+1) = 102 parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct MlpLayout {
    /// Neurons per layer, input layer first; at least two entries, all non-zero.
    pub layers: Vec<usize>,
    /// Sigmoid gain λ of eq. (3).
    pub gain: f32,
    /// Activation of the last layer.
    pub output: OutputActivation,
    /// Arithmetic of the evaluation.
    pub numerics: Numerics,
}

impl MlpLayout {
    /// The same network evaluated with `numerics`.
    pub fn with_numerics(self, numerics: Numerics) -> Self {
        Self { numerics, ..self }
    }

    /// Number of network inputs.
    pub fn inputs(&self) -> usize {
        self.layers[0]
    }

    /// Number of network outputs.
    pub fn outputs(&self) -> usize {
        self.layers[self.layers.len() - 1]
    }

    /// Number of parameters (weights and thresholds), i.e. the particle's dimension.
    pub fn params(&self) -> usize {
        self.layers.windows(2).map(|w| (w[0] + 1) * w[1]).sum()
    }

    /// The widest non-input layer (scratch size per sample).
    pub fn max_width(&self) -> usize {
        self.layers[1..].iter().copied().max().unwrap_or(0)
    }

    /// Offset of layer `l`'s (0-based, `l < layers.len() - 1`) first parameter in a particle.
    pub fn layer_offset(&self, l: usize) -> usize {
        self.layers
            .windows(2)
            .take(l)
            .map(|w| (w[0] + 1) * w[1])
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_network_has_102_parameters() {
        let net = MlpLayout {
            layers: vec![2, 20, 2],
            gain: 1.0,
            output: OutputActivation::Linear,
            numerics: Numerics::Exact,
        };
        assert_eq!(net.params(), 102);
        assert_eq!(net.layer_offset(1), 60);
        assert_eq!(net.max_width(), 20);
    }
}
