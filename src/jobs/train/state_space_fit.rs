//! A neural state-space job (`--model ss`): its checks, its simulation objective over the
//! training windows, started from the realisation of the job's ARX model, its PSO, LM or
//! PSO–LM run and its result.

use std::time::Instant;

use super::narx_fit::arx_of;
use super::result::Fitted;
use super::selection::Selection;
use super::{Gradient, Optimised, Prepared, TrainJob, TrainResult};

use crate::backend::HostObjective;
use crate::backend::{Backend, StateSpaceSimulation};
use crate::error::{ConfigError, Error};
use crate::identification::simulation::{Fit, SimulationObjective};
use crate::identification::state_space::realise;
use crate::net::{self, MlpLayout, Numerics, OutputActivation};
use crate::optim::driver::Observer;
use crate::optim::early_stop::HeldOutError;
use crate::optim::lm_sim::LmSimulation;
use crate::optim::outcome::Outcome;
use crate::optim::EarlyStopping;
use psonn_fallback::ss_sim::StateSpaceLayout;

impl TrainJob {
    /// The state-space model's layout on the job's columns.
    fn state_space_layout(&self) -> Result<StateSpaceLayout, Error> {
        let (Some(spec), Some(lags)) = (self.model.state_space(), &self.lags) else {
            return Err(ConfigError::new(
                "model",
                "a state-space model is of a time series: give ⟨lags=N,N⟩",
            )
            .into());
        };
        Ok(spec.layout(
            lags,
            (self.spec.inputs.len(), self.spec.outputs.len()),
            self.gain,
        )?)
    }

    /// The checks of a state-space job that differ from a network's; returns a network of the
    /// data's shape (regressors, f's and g's hidden neurons, outputs: what the checks every
    /// model shares read, never trained) and the model's parameters per particle.
    pub(super) fn validate_state_space(&self) -> Result<(MlpLayout, usize), Error> {
        let layout = self.state_space_layout()?;
        let refuse = |flag: &'static str, why: &str| Err(ConfigError::new(flag, why).into());
        if self.method.gradient() == Some(Gradient::Bp) {
            return refuse(
                "method",
                "a state-space model is fitted by a swarm (pso, pso-lm, clpso) or lm (bp fits a network's one-step error)",
            );
        }
        if self.numerics == Numerics::Fast {
            return refuse(
                "numerics",
                "a state-space model is simulated in exact arithmetic on both backends; use ⟨numerics=exact⟩",
            );
        }
        if self.init_from.is_some() || self.init_from_arx {
            return refuse(
                "init-from",
                "a state-space model always starts from its ARX realisation",
            );
        }
        if let Some(es) = &self.early_stopping {
            if self.method.gradient() != Some(Gradient::Lm)
                && es.patience != EarlyStopping::NARX.patience
            {
                return refuse(
                    "patience",
                    "a swarm runs every iteration: ⟨validation-split⟩ alone selects its model",
                );
            }
            es.validate()?;
        }
        if self.output != OutputActivation::Linear {
            return refuse(
                "output-activation",
                "a state-space model's outputs are linear (C x + g(x))",
            );
        }
        let regressors = layout.encoder_inputs();
        let stand_in = net::layout(
            &[regressors, layout.hidden, layout.outputs],
            self.gain,
            OutputActivation::Linear,
        )?;
        Ok((stand_in, layout.params()))
    }

    /// The state-space problem of the job's training windows, started from the realisation of
    /// its ARX model (the origin), over windows of the job's horizon (`--fit one-step`: windows
    /// of one step, the one-step prediction from each encoded state), with model selection's
    /// held-out segment (the latest training rows) where the job selects.
    pub(super) fn state_space_problem(
        &self,
        prepared: &Prepared,
    ) -> Result<
        (
            StateSpaceLayout,
            StateSpaceSimulation,
            Option<StateSpaceSimulation>,
        ),
        Error,
    > {
        let layout = self.state_space_layout()?;
        let arx = arx_of(&prepared.data)?;
        let origin = realise(&arx, &layout, self.seed);
        let horizon = match self.fit {
            Fit::OneStep => Some(1),
            Fit::Simulation { horizon } => horizon,
        };
        // With model selection the latest training rows are held out of the fitted windows.
        let held = self
            .early_stopping
            .as_ref()
            .map_or(0, |es| es.split(&prepared.data.train).1.len);
        // The NARX simulations of the same lags hold the normalised series and the windows.
        let of = |narx: &SimulationObjective| {
            let narx = narx.problem();
            StateSpaceSimulation {
                layout,
                u: narx.u.clone(),
                y: narx.y.clone(),
                windows: narx.windows.clone(),
                origin: origin.clone(),
            }
        };
        let problem = of(&self.fitted_simulation(prepared, held, horizon)?);
        let held_out = match self.held_out_simulation(prepared, held)? {
            Some(held_out) if held > 0 => Some(of(&held_out)),
            _ => None,
        };
        Ok((layout, problem, held_out))
    }

    /// The run of a state-space model and its result ([`TrainJob::state_space_problem`]): PSO
    /// (PSO–LM) with the swarm's positions offsets from the ARX realisation, or LM from the
    /// realisation itself.
    pub(super) fn run_state_space(
        &self,
        backend: &dyn Backend,
        prepared: &Prepared,
        observer: &mut dyn Observer,
    ) -> Result<Outcome<Box<TrainResult>>, Error> {
        let (layout, problem, held_out) = self.state_space_problem(prepared)?;
        let start = Instant::now();
        let trained = if self.method.gradient() == Some(Gradient::Lm) {
            // LM from the realisation (its parameters, not offsets); with a held-out segment,
            // early stopping on its free run.
            let criterion = held_out.map(|mut h| {
                h.origin.fill(0.0);
                Box::new(move |w: &[f32]| {
                    let mut e = [0.0f32];
                    h.evaluate(w, &mut e);
                    e[0] as f64
                }) as HeldOutError
            });
            let lm = LmSimulation::new(&problem, &problem.origin, &self.lm);
            self.descend(Box::new(lm), self.lm.epochs, criterion, observer)?
        } else {
            let selection = held_out.map(Selection::new);
            let data = &prepared.data;
            let done = match self.run_pso(
                backend,
                &prepared.layout,
                &data.train,
                (None, Some(&problem), selection.as_ref()),
                observer,
            )? {
                Outcome::Finished(done) => done,
                Outcome::Paused(pause) => return Ok(Outcome::Paused(pause)),
            };
            let weights = problem
                .origin
                .iter()
                .zip(&done.weights)
                .map(|(o, x)| o + x)
                .collect();
            Optimised { weights, ..done }
        };
        let wall = start.elapsed().as_secs_f64();
        Ok(Outcome::Finished(Box::new(self.result(
            backend,
            prepared,
            (trained, Fitted::StateSpace(&layout)),
            wall,
        )?)))
    }
}
