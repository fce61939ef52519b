//! `psonn reproduce`'s `report.md`: Table 2 beside the paper's values, E_T and the crossing per
//! method, the swarm variant's and the controllers' tables, and the figures of seed 1.

use std::fmt::Write as _;

use super::{
    ExperimentSummary, ReproduceConfig, PAPER_BP_E_T, PAPER_CROSSING, PAPER_PSO_E_T, PAPER_TABLE_2,
};
use crate::identification::metrics::Stat;
use crate::optim::{BpMode, BpStep, VelocityRule};

fn pm(s: Stat, digits: usize) -> String {
    format!("{:.*} ± {:.*}", digits, s.mean, digits, s.std)
}

/// `report.md`.
pub(super) fn report(
    cfg: &ReproduceConfig,
    summaries: &[ExperimentSummary],
    backend: &str,
) -> String {
    let mut r = String::new();
    report_intro(&mut r, cfg, backend);
    table_2(&mut r, summaries);
    error_table(&mut r, summaries);
    variant_table(&mut r, summaries);
    control_table(&mut r, summaries);
    figures(&mut r, summaries);
    r
}

/// The report's heading and the set-up it ran.
fn report_intro(r: &mut String, cfg: &ReproduceConfig, backend: &str) {
    let _ = writeln!(
        r,
        "# PSO-NN vs BP-NN vs LM-NN on the simulated ARTISAN robot\n"
    );
    let _ = writeln!(
        r,
        "Reproduction of Daş, Dülger & Kapucu (2011) by `psonn reproduce` on {backend}: 2-20-2 network, λ = 1, linear outputs; \
PSO-NN with {} particles, {} iterations, c1 = {}, c2 = {}, inertia {}, v_max = {}; BP-NN {} epochs, η = {} ({}) on the mean error \
E_T / N, α = {}, {} updates; LM-NN (Levenberg–Marquardt, trainlm's μ schedule from μ = {}) up to {} epochs; both gradient \
methods from the best particle of the same initial swarm. Seeds 1…{}; mean ± std over seeds. Data: the simulator's recordings \
(plants.md §2.5), interleaved split, the paper's ranges. CR = 100·(1 − mean |error|) on the normalised scale \
(psonn's definition; the paper does not define CR).\n",
        cfg.pso.particles,
        cfg.pso.iterations,
        cfg.pso.c1,
        cfg.pso.c2,
        match cfg.pso.inertia {
            VelocityRule::Constant { w } => format!("w = {w}"),
            VelocityRule::Linear { start, end } => format!("{start} → {end}"),
            VelocityRule::Constriction { chi } => format!("constriction χ = {chi}"),
            VelocityRule::Competitive { phi } => format!("competitive φ = {phi}"),
            VelocityRule::Comprehensive { start, end, gap } => {
                format!("comprehensive learning, {start} → {end}, gap {gap}")
            }
        },
        cfg.pso.v_max,
        cfg.bp.epochs,
        cfg.bp.learning_rate,
        match cfg.bp.step {
            BpStep::Adaptive => "bold-driver start",
            BpStep::Fixed => "fixed",
        },
        cfg.bp.momentum,
        match cfg.bp.mode {
            BpMode::Batch => "batch",
            BpMode::Online => "per-sample",
        },
        cfg.lm.mu,
        cfg.lm.epochs,
        cfg.seeds
    );
}

/// Table 2: test correction rates per output, psonn's three methods beside the paper's two.
fn table_2(r: &mut String, summaries: &[ExperimentSummary]) {
    let _ = writeln!(r, "## Table 2: test correction rates [%]\n");
    let _ = writeln!(
        r,
        "| experiment | output | PSO-NN (psonn) | BP-NN (psonn) | LM-NN (psonn) | PSO-NN (paper) | BP-NN (paper) |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|---|");
    for s in summaries {
        let paper = match s.experiment.as_str() {
            "arbitrary" => Some(PAPER_TABLE_2[0]),
            "circle" => Some(PAPER_TABLE_2[1]),
            _ => None,
        };
        for (k, out) in ["θ2", "L2"].iter().enumerate() {
            let (p, b) = paper.map_or(("n/a".into(), "n/a".into()), |t| {
                (t[k].0.to_string(), t[k].1.to_string())
            });
            let _ = writeln!(
                r,
                "| {} ({} samples) | {out} | {} | {} | {} | {p} | {b} |",
                s.experiment,
                s.samples,
                pm(s.pso.test_correction_rate[k], 2),
                pm(s.bp.test_correction_rate[k], 2),
                pm(s.lm.test_correction_rate[k], 2)
            );
        }
    }
    let _ = writeln!(
        r,
        "\nThe paper's values are from its real rig, psonn's from its simulated one: compare which method wins and by how \
much, not the digits. The paper does not define CR; psonn's definition is stated above.\n"
    );
}

/// E_T after the run, wall times, and the iterations from which PSO-NN stays below each
/// gradient method.
fn error_table(r: &mut String, summaries: &[ExperimentSummary]) {
    let _ = writeln!(r, "## Training error E_T after the run\n");
    let _ = writeln!(
        r,
        "| experiment | PSO-NN | BP-NN | LM-NN | PSO-NN lower than BP-NN / LM-NN in |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|");
    for s in summaries {
        let _ = writeln!(
            r,
            "| {} | {} | {} | {} | {}/{} / {}/{} seeds |",
            s.experiment,
            pm(s.pso.e_t, 6),
            pm(s.bp.e_t, 6),
            pm(s.lm.e_t, 6),
            s.pso_wins,
            s.crossing.len(),
            s.pso_wins_over_lm,
            s.crossing_lm.len(),
        );
    }
    let _ = writeln!(
        r,
        "| paper | {PAPER_PSO_E_T} | {PAPER_BP_E_T} | | PSO-NN stays below BP-NN from iteration {PAPER_CROSSING} |\n"
    );
    let _ = writeln!(r, "## Wall time per run [s] and epochs run\n");
    let _ = writeln!(r, "| experiment | PSO-NN | BP-NN | LM-NN | LM-NN epochs |");
    let _ = writeln!(r, "|---|---|---|---|---|");
    for s in summaries {
        let _ = writeln!(
            r,
            "| {} | {} | {} | {} | {} |",
            s.experiment,
            pm(s.pso.wall_time_s, 3),
            pm(s.bp.wall_time_s, 3),
            pm(s.lm.wall_time_s, 3),
            pm(s.lm.iterations, 0),
        );
    }
    let _ = writeln!(
        r,
        "\n## The iteration from which PSO-NN stays below (per seed; never: it does not)\n"
    );
    let _ = writeln!(r, "| experiment | under BP-NN | under LM-NN |");
    let _ = writeln!(r, "|---|---|---|");
    let list = |c: &[Option<u32>]| {
        c.iter()
            .map(|c| c.map_or("never".to_string(), |i| i.to_string()))
            .collect::<Vec<_>>()
            .join(", ")
    };
    for s in summaries {
        let _ = writeln!(
            r,
            "| {} | {} | {} |",
            s.experiment,
            list(&s.crossing),
            list(&s.crossing_lm)
        );
    }
    let _ = writeln!(r, "| paper | {PAPER_CROSSING} | |\n");
}

/// The swarm run beside the paper's, when there is one.
fn variant_table(r: &mut String, summaries: &[ExperimentSummary]) {
    let Some((label, about)) = summaries.iter().find_map(|s| {
        s.variant
            .as_ref()
            .map(|v| (v.label.clone(), v.about.clone()))
    }) else {
        return;
    };
    let _ = writeln!(
        r,
        "## Beside the paper's swarm: {label}\n\nNot the paper's method: {about}, from the same seeds; \
BP-NN and LM-NN as above.\n"
    );
    let _ = writeln!(
        r,
        "| experiment | E_T | lower than BP-NN / LM-NN in | test CR θ2 / L2 [%] | wall per run [s] |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|");
    for s in summaries {
        if let Some(v) = &s.variant {
            let m = &v.summary;
            let _ = writeln!(
                r,
                "| {} | {} | {}/{} / {}/{} seeds | {} / {} | {} |",
                s.experiment,
                pm(m.e_t, 6),
                v.wins_over_bp,
                s.crossing.len(),
                v.wins_over_lm,
                s.crossing.len(),
                pm(m.test_correction_rate[0], 2),
                pm(m.test_correction_rate[1], 2),
                pm(m.wall_time_s, 3)
            );
        }
    }
    let _ = writeln!(r);
}

/// The controller trained on the identified model, in closed loop on the simulator.
fn control_table(r: &mut String, summaries: &[ExperimentSummary]) {
    let _ = writeln!(
        r,
        "## Control: a PSO-trained correction on the identified model (the paper's Figure 2)\n"
    );
    let _ = writeln!(
        r,
        "Seed 1's PSO-NN model M stands in for the plant; PSO (30 particles, 600 iterations) trains a reference correction \
c = r + δ(r), δ a 2-10-2 network, so that M(c) follows r on the training references. The position loops of the simulator are \
then commanded c(t) instead of r(t). Tracking error of the noise-free response against the desired trajectory, RMS:\n"
    );
    let _ = writeln!(r, "| trajectory | θ2 without [°] | θ2 with [°] | L2 without [mm] | L2 with [mm] | model E_T without | with |");
    let _ = writeln!(r, "|---|---|---|---|---|---|---|");
    for s in summaries {
        if let Some(c) = &s.control {
            let _ = writeln!(
                r,
                "| {} | {:.3} | {:.3} | {:.2} | {:.2} | {:.5} | {:.5} |",
                c.trajectory,
                c.theta_rms_deg_without,
                c.theta_rms_deg_with,
                c.l_rms_mm_without,
                c.l_rms_mm_with,
                c.model_error_without,
                c.model_error_with
            );
        }
    }
    let _ = writeln!(r, "\nThe correction is static, like the model: it can remove the static part of the error (droop, gain), not the loops' lag.\n");
    let _ = writeln!(
        r,
        "The same correction trained through a dynamic model instead: a NARX network (lags 2,2, 8-10-2) fitted by PSO on its \
simulation error over the recording's first half (constriction, 200 particles, 1000 iterations), δ trained so that the model's \
free run driven by c(t) follows r(t) over the whole trajectory; and through a neural state-space model (4 states, f and g of 10, \
started from the ARX realisation, the same swarm and fit):\n"
    );
    let _ = writeln!(r, "| trajectory | model | model free-run RMS, 2nd half: θ2 [°] / L2 [cm] | θ2 with [°] | L2 with [mm] |");
    let _ = writeln!(r, "|---|---|---|---|---|");
    for s in summaries {
        let models = [
            ("NARX network", &s.control_dynamic),
            ("state space", &s.control_state_space),
        ];
        for (name, d) in models {
            let (Some(c), Some(d)) = (&s.control, d) else {
                continue;
            };
            let _ = writeln!(
                r,
                "| {} | {name} | {} | {:.3} | {:.2} |",
                c.trajectory,
                d.model_free_run_rms
                    .iter()
                    .map(|v| format!("{v:.3}"))
                    .collect::<Vec<_>>()
                    .join(" / "),
                d.theta_rms_deg_with,
                d.l_rms_mm_with
            );
        }
    }
    let _ = writeln!(r);
}

/// Links to Figures 7–9 of seed 1.
fn figures(r: &mut String, summaries: &[ExperimentSummary]) {
    let _ = writeln!(r, "## Figures (seed 1)\n");
    for s in summaries {
        let e = &s.experiment;
        let _ = writeln!(
            r,
            "* {e}: ![Figure 7](fig7-{e}.svg) ![Figure 8](fig8-{e}.svg) ![Figure 9](fig9-{e}.svg)"
        );
    }
}
