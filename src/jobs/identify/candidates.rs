//! The models `psonn identify` tries: ARX and output-error models over a range of orders, and
//! nonlinear fits described by `psonn train`'s own flags, each from several seeds.

use serde::Serialize;

use crate::error::ConfigError;

/// A model structure and how it is fitted.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Candidate {
    /// Least squares on the regressors of lags `order,order`.
    Arx {
        /// n_u = n_y.
        order: usize,
    },
    /// ARX refined on the simulation error (the output-error baseline of `psonn train`).
    Oe {
        /// n_u = n_y.
        order: usize,
    },
    /// A `psonn train` run with these flags (lags, model, method, swarm…); identify adds the
    /// data, columns, ranges, records and seed.
    Train {
        /// Its name in the report.
        name: String,
        /// The flags.
        flags: Vec<String>,
        /// The seed it is fitted with.
        seed: u64,
        /// A swarm fit of the default grid: left out of a record on which one fit would
        /// simulate more than the budget's [`SWARM_WORK_PER_BUDGET`] (a user's candidate never
        /// is).
        #[serde(skip)]
        bounded: bool,
    },
}

/// Particle·steps (particles × iterations × training rows) one default swarm fit may take per
/// unit of `--budget`: about 20 s of the CPU kernel on 2 cores. Every default swarm fit of a
/// record of up to about 4,000 estimation rows is inside it (the cascaded tanks' ss3-pso takes
/// 3.9 × 10^8 a fit), so only long records (Silverbox's 91,000 rows: 3.4 × 10^10 for ss3-pso)
/// lose them, where they would take hours on 2 cores and their LM siblings take seconds.
pub const SWARM_WORK_PER_BUDGET: u64 = 2_000_000_000;

impl Candidate {
    /// Its name in the report: `arx-3`, `oe-2`, or the train candidate's name with its seed.
    pub fn name(&self) -> String {
        match self {
            Self::Arx { order } => format!("arx-{order}"),
            Self::Oe { order } => format!("oe-{order}"),
            Self::Train { name, seed, .. } => format!("{name}/s{seed}"),
        }
    }

    /// True for ARX and OE.
    pub fn is_linear(&self) -> bool {
        !matches!(self, Self::Train { .. })
    }

    /// The flags of `psonn train` that fit it (linear models: their lags alone).
    pub fn flags(&self) -> String {
        match self {
            Self::Arx { order } | Self::Oe { order } => format!("--lags {order},{order}"),
            Self::Train { flags, .. } => flags.join(" "),
        }
    }
}

/// Flags a candidate may not set: identify sets them for every fit.
const OWN_FLAGS: [&str; 13] = [
    "--data",
    "--test-data",
    "--data-name",
    "--inputs",
    "--outputs",
    "--range",
    "--split",
    "--record",
    "--seed",
    "--out",
    "--backend",
    "--threads",
    "--resume",
];

/// Highest ARX/OE order of the default grid (n_u = n_y = 1 … this): the range an order search
/// conventionally spans, from which the blocks choose; a short record's blocks leave out the
/// orders too long for them.
pub const LINEAR_ORDERS: usize = 10;

/// A user's candidate `NAME=FLAGS` (the flags of `psonn train`), checked for the flags identify
/// sets itself; one per seed of `seeds`.
pub fn parse_candidate(text: &str, seeds: &[u64]) -> Result<Vec<Candidate>, ConfigError> {
    let Some((name, flags)) = text.split_once('=') else {
        return Err(ConfigError::new(
            "candidate",
            format!("expected NAME=FLAGS such as 'ss5=--model ss --lags 2,2 --hidden 5 --method lm', got '{text}'"),
        ));
    };
    let name = name.trim();
    if name.is_empty() || name.contains(['/', ',', ' ']) {
        return Err(ConfigError::new(
            "candidate",
            format!("'{name}': a name is one word without '/', ',' or spaces"),
        ));
    }
    let flags: Vec<String> = flags.split_whitespace().map(str::to_string).collect();
    if let Some(own) = flags
        .iter()
        .find(|f| OWN_FLAGS.iter().any(|o| f.split('=').next() == Some(*o)))
    {
        return Err(ConfigError::new(
            "candidate",
            format!("'{name}': {own} is set by identify for every fit"),
        ));
    }
    if !flags.iter().any(|f| f.starts_with("--lags")) {
        return Err(ConfigError::new(
            "candidate",
            format!("'{name}': a dynamic model needs --lags"),
        ));
    }
    Ok(seeds
        .iter()
        .map(|&seed| Candidate::Train {
            name: name.to_string(),
            flags: flags.clone(),
            seed,
            bounded: false,
        })
        .collect())
}

/// Seeds of each LM candidate per unit of budget: an LM fit takes seconds where a swarm takes a
/// minute, and its result depends on the seed (f's and g's hidden weights) more than a swarm's.
pub const LM_SEEDS: u32 = 3;

/// One nonlinear fit of the default grid: its name, its `psonn train` flags, and whether it is
/// an LM fit ([`LM_SEEDS`] seeds a unit of budget) or a swarm (one).
pub struct DefaultFit {
    /// The name.
    pub name: &'static str,
    /// The flags.
    pub flags: String,
    /// Fitted by LM.
    pub lm: bool,
}

/// The nonlinear fits of the default grid for a record of `inputs` and `outputs` columns. The
/// state-space model of three lags and ten neurons by LM with its held-out stop, with fixed
/// epoch counts (which CV chooses among: the best count depends on the record) and by
/// multiple shooting; the same model by the swarm; NARX networks on their simulation and
/// one-step errors, and a network beside a linear path. Sizes follow the columns.
pub fn default_nonlinear(inputs: usize, outputs: usize) -> Vec<DefaultFit> {
    let narx = format!(
        "--lags 3,3 --layers {},10,{outputs}",
        3 * (inputs + outputs)
    );
    let ss = "--model ss --lags 3,3 --hidden 10";
    let lm = |epochs: u32, extra: &str| {
        format!("{ss} --method lm --validation-split 0 --iterations {epochs}{extra}")
    };
    let fit = |name, flags: String, lm| DefaultFit { name, flags, lm };
    vec![
        fit("ss3-lm", format!("{ss} --method lm"), true),
        fit("ss3-lm30", lm(30, ""), true),
        fit("ss3-lm100", lm(100, ""), true),
        fit("ss3-lm300", lm(300, ""), true),
        fit("ss3-lm300-h200", lm(300, " --horizon 200"), true),
        fit(
            "ss3-pso",
            format!("{ss} --velocity constriction --particles 100 --iterations 5000"),
            false,
        ),
        fit(
            "narx3-sim",
            format!("{narx} --fit simulation --velocity constriction --particles 100 --iterations 1000"),
            false,
        ),
        fit(
            "narx3-onestep",
            format!("{narx} --fit one-step --velocity constriction --particles 200 --iterations 2000"),
            false,
        ),
        fit(
            "narxlin3-sim",
            format!(
                "--model narx-linear --lags 3,3 --layers {},5,{outputs} --fit simulation --velocity constriction --particles 100 --iterations 1000",
                3 * (inputs + outputs)
            ),
            false,
        ),
    ]
}

/// The default grid at `budget` (1: the default): ARX and OE of orders 1 … `orders`
/// ([`LINEAR_ORDERS`] by default), then each of [`default_nonlinear`]'s fits from `budget`
/// seeds from `seed` on ([`LM_SEEDS`] times as many for an LM fit).
pub fn default_grid(
    (inputs, outputs): (usize, usize),
    budget: u32,
    seed: u64,
    orders: usize,
) -> Vec<Candidate> {
    let mut grid = linear_grid(orders);
    grid.extend(nonlinear_grid(inputs, outputs, budget, seed));
    grid
}

/// Each default nonlinear fit from `budget` seeds from `seed` on ([`LM_SEEDS`] times as many
/// for an LM fit).
fn nonlinear_grid(inputs: usize, outputs: usize, budget: u32, seed: u64) -> Vec<Candidate> {
    let mut grid = Vec::new();
    for fit in default_nonlinear(inputs, outputs) {
        let seeds = budget.max(1) * if fit.lm { LM_SEEDS } else { 1 };
        for s in 0..u64::from(seeds) {
            grid.push(Candidate::Train {
                name: fit.name.to_string(),
                flags: fit.flags.split_whitespace().map(str::to_string).collect(),
                seed: seed + s,
                bounded: !fit.lm,
            });
        }
    }
    grid
}

/// ARX and OE of orders 1 … `orders`.
pub fn linear_grid(orders: usize) -> Vec<Candidate> {
    (1..=orders)
        .flat_map(|order| [Candidate::Arx { order }, Candidate::Oe { order }])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_candidate_may_not_set_what_identify_sets() {
        let e = parse_candidate("x=--lags 2,2 --seed 3", &[1]).unwrap_err();
        assert!(
            e.reason.contains("--seed is set by identify"),
            "{}",
            e.reason
        );
        let e = parse_candidate("x=--layers 2,5,1", &[1]).unwrap_err();
        let words = crate::vocabulary::Vocabulary::Flags.words(&e.reason);
        assert!(words.contains("needs --lags"), "{words}");
        assert!(parse_candidate("no-equals", &[1]).is_err());
    }

    #[test]
    fn a_candidate_is_fitted_once_per_seed() {
        let c = parse_candidate("ss=--model ss --lags 2,2", &[4, 5]).unwrap();
        assert_eq!(c.len(), 2);
        assert_eq!(c[1].name(), "ss/s5");
        assert_eq!(c[1].flags(), "--model ss --lags 2,2");
    }

    #[test]
    fn the_default_grid_grows_with_the_budget_and_keeps_every_linear_order() {
        let one = default_grid((1, 1), 1, 1, LINEAR_ORDERS);
        let four = default_grid((1, 1), 4, 1, LINEAR_ORDERS);
        assert_eq!(
            one.iter().filter(|c| c.is_linear()).count(),
            2 * LINEAR_ORDERS
        );
        assert_eq!(
            four.len() - 2 * LINEAR_ORDERS,
            4 * (one.len() - 2 * LINEAR_ORDERS)
        );
        // Every candidate of the smaller budget is in the larger one.
        assert!(one.iter().all(|c| four.contains(c)));
    }
}
