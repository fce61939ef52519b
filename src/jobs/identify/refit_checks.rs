//! The checks a refit on the whole estimation part must pass before it is handed over: its free
//! run there judged as a held-out block's, its early stopping past its start, a nonlinear
//! refit's free run there within the output's own spread, and its runs from the later blocks'
//! starts below the best linear candidate's CV score.

use super::{folds, score, seed_mean, Data, Disqualified};
use crate::identification::model::Model;
use crate::identification::narx::Fit;
use crate::jobs::train::TrainResult;

/// Why a refitted model (as fitted, without the outputs' limits) may not be handed over: its free
/// run over the whole estimation part (from its first measured samples) judged as a held-out
/// block's is; and for a nonlinear refit (`result`, its fit's result; None for a linear one),
/// its early stopping kept its start ([`kept_start`]) or that run drifts off ([`drift_note`])
/// (the report's note; None when it passes). One simulation serves every check.
pub(super) fn refit_fault(
    model: &Model,
    data: &Data,
    result: Option<&TrainResult>,
) -> Option<String> {
    let failed = |message: String| Some(refit_note(&Disqualified::Failed { message }));
    let layout = match model.layout() {
        Ok(l) => l,
        Err(e) => return failed(e.to_string()),
    };
    let (runs, fits) = match model.simulate(&layout, &data.estimation) {
        Ok(Some(simulated)) => simulated,
        Ok(None) => return result.and_then(kept_start),
        Err(e) => return failed(e.to_string()),
    };
    if let Err(why) = data.judge(&runs.truth, runs.free).0 {
        return Some(refit_note(&why));
    }
    let result = result?;
    kept_start(result).or_else(|| drift_note(&fits.free_run))
}

/// Why a gradient refit may not be handed over: its early stopping kept epoch 0, the weights it
/// started from (a state-space model's: the ARX realisation of its lags, which simulates as
/// that linear candidate does), so the model handed over would not be the fit the blocks scored
/// but its start, whose own CV score is another candidate's (the report's note; None otherwise).
fn kept_start(r: &TrainResult) -> Option<String> {
    (r.summary.method.is_gradient() && r.summary.kept_epoch == Some(0)).then(|| {
        format!(
            "{REFIT_REFUSED}, its early stopping kept epoch 0: the model would be the weights it started from, not a fit of them"
        )
    })
}

/// Why a nonlinear refit (a chosen mean's member too) may not be handed over although its run
/// over the whole estimation part stays in the measured range: that free run's `fits` (from its
/// first samples) say it misses the measured output by more than the output's own spread there
/// (a negative fit, which every psonn report calls diverged). Those are rows it was fitted on,
/// and the held-out blocks, a quarter of them each, test shorter runs: a model that drifts off
/// over the whole part (a one-step fit of a plant that is unstable in open loop) drifts off the
/// test part too, and averaged with others it drags their mean off (the report's note; None
/// when it passes).
fn drift_note(fits: &[Fit]) -> Option<String> {
    let drifted: Vec<String> = fits
        .iter()
        .filter(|f| f.diverged)
        .map(|f| format!("{} fit {:.1} %", f.output, f.fit_percent))
        .collect();
    (!drifted.is_empty()).then(|| {
        format!(
            "{REFIT_REFUSED}, its free run there (rows it was fitted on) misses by more than the output's spread ({}): diverged",
            drifted.join(", ")
        )
    })
}

/// Why a nonlinear refit may not be handed over although its run from the estimation part's
/// first samples passes: started from the first samples of each later block, as a held-out block
/// is, its free runs (a mean's: the mean of its members' runs, a member once per draw) do not
/// score below `linear_cv`, the best linear candidate's CV score. Those rows were part of its
/// fit, which flatters it, so a refit that does not beat the linear model there cannot be
/// expected to beat it from a new start (the test part's); its block fits did, and the refit is
/// one more draw. A state-space model fitted on one long free run has seen one start of its
/// encoder, and a draw whose encoder misreads other starts shows here (the report's note; None
/// when it passes).
pub(super) fn restart_fault(
    models: &[&Model],
    data: &Data,
    folds: &[folds::Fold],
    linear_cv: f64,
) -> Option<String> {
    let refused = |f: &folds::Fold, why: String| {
        Some(format!(
            "{REFIT_REFUSED}, its free run from the first samples of rows {}..{} failed{why}",
            f.block.start, f.block.end
        ))
    };
    let layouts = models
        .iter()
        .map(|m| m.layout())
        .collect::<Result<Vec<_>, _>>();
    let layouts = match layouts {
        Ok(l) => l,
        Err(e) => return Some(format!("{REFIT_REFUSED}, its model failed: {e}")),
    };
    let mut scores = Vec::new();
    for f in folds.iter().filter(|f| f.block.start > 0) {
        let mut runs = Vec::with_capacity(models.len());
        for (model, layout) in models.iter().zip(&layouts) {
            match model.simulate(layout, &f.held_out) {
                Ok(Some((r, _))) => runs.push(r),
                Ok(None) => return None,
                Err(e) => return refused(f, format!(": {e}")),
            }
        }
        let mean = seed_mean::mean_run(&runs.iter().map(|r| &r.free).collect::<Vec<_>>());
        // Every run ends at the block's last row, the truth with it.
        let truth = &runs.first()?.truth;
        let measured = &truth[truth.len() - mean.len()..];
        match data.judge(measured, mean).0 {
            Ok(s) => scores.push(s.score),
            Err(why) => return refused(f, format!(" the blocks' rule: {why}")),
        }
    }
    let restart = score::cv_score(&scores)?;
    (restart >= linear_cv).then(|| {
        format!(
            "{REFIT_REFUSED}, its free runs from the first samples of the later blocks score {restart:.4} there (rows it was fitted on), not below the best linear candidate's CV score {linear_cv:.4}"
        )
    })
}

/// How the note on a candidate begins whose refit (or a member's) failed the checks on the
/// whole estimation part.
pub const REFIT_REFUSED: &str = "not eligible: refitted on the whole estimation part";

/// The report's note on a candidate whose refit's run over the estimation part failed the
/// blocks' rule.
fn refit_note(why: &Disqualified) -> String {
    format!("{REFIT_REFUSED}, its free run there failed the blocks' rule: {why}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jobs::identify::fitted_on;
    use crate::jobs::identify::fixtures::default_job;

    #[test]
    fn a_refit_is_refused_when_its_runs_from_the_later_blocks_do_not_beat_the_linear_cv_score() {
        let (_dir, job) = default_job(400);
        let templates = job.validate().unwrap();
        let data = job.data().unwrap();
        let folds = job.prepare(&templates, &data).unwrap();
        assert_eq!(job.candidates[0].name(), "arx-1");
        let backend = crate::backend::cpu::CpuBackend::new(1).unwrap();
        let refit = fitted_on(&templates[0], &data.spec, &data.estimation, &data.test);
        let (arx, _) = job
            .linear_fit(&backend, &job.candidates[0], &refit)
            .unwrap();
        // ARX-1 (its input lag starts at delay 1; this plant's y answers u at the same step):
        // from each later block's start its free run scores 0.08 (RMS over the output's
        // spread), below a bar of 0.5, not below 0.05.
        assert_eq!(restart_fault(&[&arx], &data, &folds, 0.5), None);
        assert_eq!(restart_fault(&[&arx, &arx], &data, &folds, 0.5), None);
        let why = restart_fault(&[&arx], &data, &folds, 0.05).unwrap();
        assert!(why.starts_with(REFIT_REFUSED), "{why}");
        assert!(
            why.contains("score 0.0800 there (rows it was fitted on), not below the best linear candidate's CV score 0.0500"),
            "{why}"
        );
        // A member whose output is stuck at its range's floor drags the mean's runs off.
        let stuck = Model {
            weights: vec![-50.0; arx.weights.len()],
            ..arx.clone()
        };
        assert!(restart_fault(&[&stuck], &data, &folds, 0.5).is_some());
        assert!(restart_fault(&[&arx, &stuck], &data, &folds, 0.5).is_some());
    }

    #[test]
    fn a_nonlinear_refit_is_refused_when_its_free_run_over_the_estimation_part_misses_by_more_than_its_spread(
    ) {
        let (_dir, job) = default_job(400);
        let templates = job.validate().unwrap();
        let data = job.data().unwrap();
        let backend = crate::backend::cpu::CpuBackend::new(1).unwrap();
        let refit = fitted_on(&templates[0], &data.spec, &data.estimation, &data.test);
        let (arx, _) = job
            .linear_fit(&backend, &job.candidates[0], &refit)
            .unwrap();
        // A nonlinear fit's result (its early stopping past epoch 0) marks a refit nonlinear.
        let i = job
            .candidates
            .iter()
            .position(|c| c.name() == "ss3-lm/s1")
            .unwrap();
        let nonlinear = fitted_on(&templates[i], &data.spec, &data.estimation, &data.test);
        let mut r = nonlinear
            .run(&backend, &mut |_: crate::optim::Progress| {})
            .unwrap();
        r.summary.kept_epoch = None;
        assert_eq!(refit_fault(&arx, &data, Some(&r)), None);
        // Stuck at its range's floor (every weight zero: the normalised output 0): inside the
        // measured range, farther from the output than its mean is. A linear refit is not
        // judged by the drift rule.
        let stuck = Model {
            weights: vec![0.0; arx.weights.len()],
            ..arx.clone()
        };
        assert_eq!(refit_fault(&stuck, &data, None), None);
        let why = refit_fault(&stuck, &data, Some(&r)).unwrap();
        assert!(why.starts_with(REFIT_REFUSED), "{why}");
        assert!(
            why.contains("misses by more than the output's spread (y fit -"),
            "{why}"
        );
        assert!(why.ends_with("): diverged"), "{why}");
    }

    #[test]
    fn a_gradient_refit_whose_early_stopping_kept_epoch_0_is_refused_as_its_own_start() {
        let (_dir, job) = default_job(400);
        let templates = job.validate().unwrap();
        let data = job.data().unwrap();
        let i = job
            .candidates
            .iter()
            .position(|c| c.name() == "ss3-lm/s1")
            .unwrap();
        let backend = crate::backend::cpu::CpuBackend::new(1).unwrap();
        let refit = fitted_on(&templates[i], &data.spec, &data.estimation, &data.test);
        let mut r = refit
            .run(&backend, &mut |_: crate::optim::Progress| {})
            .unwrap();
        r.summary.kept_epoch = Some(0);
        let why = kept_start(&r).unwrap();
        assert!(why.starts_with(REFIT_REFUSED), "{why}");
        assert!(why.contains("kept epoch 0"), "{why}");
        // A later epoch is a fit; a swarm's iteration 0 is the best of its initial particles.
        r.summary.kept_epoch = Some(4);
        assert_eq!(kept_start(&r), None);
        r.summary.kept_epoch = None;
        assert_eq!(kept_start(&r), None);
        r.summary.kept_epoch = Some(0);
        r.summary.method = crate::jobs::train::Method::PSO_LM;
        assert_eq!(kept_start(&r), None);
    }
}
