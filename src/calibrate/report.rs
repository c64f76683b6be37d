//! The calibration report: report.json, report.md and, per run, a picture of
//! measured vs simulated roll rate, lateral acceleration and roll angle
//! before (baseline) and after (with the chosen effect).

use super::objective::{Fit, Problem, RunFit};
use super::search::Calibrated;
use super::space::families;
use super::{rms_roll_rate, Calibration, MIN_ROLL_RATE_IMPROVEMENT};
use crate::io::output::{with_atomic_path, write_atomic};
use crate::io::plot::{stacked_panels, Panel, Series};
use anyhow::Result;
use serde_json::{json, Value};
use std::path::Path;

fn params_json(c: &Calibrated) -> Value {
    let fam = families().into_iter().find(|f| f.name == c.family).unwrap();
    let mut m = serde_json::Map::new();
    for (k, p) in fam.params.iter().enumerate() {
        m.insert(p.name.into(), json!(p.value(c.x[k])));
        m.insert(format!("{}_sigma", p.name), json!(p.value_sigma(c.x[k], c.sigma[k])));
    }
    let names = ["gyro_x_radps", "gyro_y_radps", "gyro_z_radps", "acc_x_mps2", "acc_y_mps2", "acc_z_mps2"];
    for (n, b) in names.iter().zip(c.fit.biases) {
        m.insert(format!("bias_{n}"), json!(b));
    }
    Value::Object(m)
}

fn outcome_matches(f: &Fit) -> bool {
    Problem::outcome_mismatches(f) == 0
}

fn outcome_match(r: &RunFit) -> Option<bool> {
    Some(r.measured_rolled_over? == r.simulated_rolled_over?)
}

fn runs_json(f: &Fit) -> Value {
    json!(f
        .runs
        .iter()
        .map(|r| json!({
            "id": r.id,
            "rms_roll_rate_radps": r.rms_roll_rate_radps,
            "rms_acc_y_mps2": r.rms_acc_y_mps2,
            "rms_roll_rate_whole_run_radps": r.rms_roll_rate_whole_radps,
            "window_end_s": r.window_end_s,
            "rolled_over_sim": r.simulated_rolled_over,
            "rolled_over_measured": r.measured_rolled_over,
            "peak_roll_sim_deg": r.peak_roll_sim_deg,
            "peak_roll_measured_deg": r.peak_roll_meas_deg,
            "peak_roll_error_deg": r.peak_roll_sim_deg - r.peak_roll_meas_deg,
        }))
        .collect::<Vec<_>>())
}

fn summary(c: &Calibrated) -> Value {
    json!({
        "params": params_json(c),
        "rms_roll_rate_radps": rms_roll_rate(c),
        "chi2_per_sample": c.fit.objective / c.fit.samples.max(1) as f64,
        "outcome_matches": outcome_matches(&c.fit),
        "runs": runs_json(&c.fit),
    })
}

/// The calibrated soil as a soil file: c_S, d_S, mu_SN and, in its
/// `[effects]` table, every parameter of the chosen effect (its strength as
/// calibrated, its shape parameters at their defaults). Loadable by
/// `run --soil`, `critical --soil`, `synth-series --soil` and study files.
pub fn soil_toml(problem: &Problem, o: &Calibration) -> String {
    use std::fmt::Write;
    let fin = o.final_calibrated();
    let c = &fin.candidate;
    let mut t = String::new();
    let effect = o.chosen.map(|i| o.candidates[i].effect.as_str());
    let _ = writeln!(
        t,
        "# Calibrated by `rollmap calibrate` from the series `{}` ({} runs).",
        problem.series.spec.name,
        problem.series.runs.len()
    );
    let _ = writeln!(
        t,
        "# Final model: the baseline{}. Uncertainty: posterior.csv and report.md beside this file.",
        effect.map(|e| format!(" with `{e}`")).unwrap_or_default()
    );
    if !o.adequacy.adequate {
        let _ = writeln!(t, "# NOT ADEQUATE (report.md): {}", o.adequacy.reasons.join(" / "));
    }
    let _ = writeln!(t, "name = {:?}", format!("calibrated-{}", problem.series.spec.name));
    let _ = writeln!(
        t,
        "description = {:?}",
        format!("calibrated to the series {}{}", problem.series.spec.name, effect.map(|e| format!(", effect {e}")).unwrap_or_default())
    );
    let _ = writeln!(t, "c_s_npm = {:?}", c.c_s_npm);
    let _ = writeln!(t, "d_s_nspm = {:?}", c.d_s_nspm);
    let _ = writeln!(t, "mu_sn = {:?}", c.mu_sn);
    let _ = writeln!(t, "v_eps_mps = {:?}", problem.v_eps_mps);
    if let Some(def) = effect.and_then(crate::physics::effects::effect) {
        let _ = writeln!(t, "\n[effects]");
        for p in def.params {
            let _ = writeln!(t, "{} = {:?}  # [{}] {}", p.name, c.effects.get(p.name).unwrap_or(p.neutral), p.unit, p.words);
        }
    }
    if let Some(m) = &o.model_error {
        let _ = writeln!(t, "\n# The model calibrated to this soil predicts runs it has not seen off by this in sled speed");
        let _ = writeln!(
            t,
            "# (+-{:.2} km/h; report.md \"Fit for prediction\"): critical speeds from it carry that error.",
            m.vcrit_sd_mps * 3.6
        );
        let _ = writeln!(t, "[model_error]");
        let _ = writeln!(t, "vcrit_sd_mps = {:?}", m.vcrit_sd_mps);
        let _ = writeln!(t, "dof = {}", m.dof);
        let _ = writeln!(t, "kind = {:?}", m.kind);
    }
    t
}

/// The posterior samples as CSV: weight, chi2, then every parameter of the
/// final family by its soil-file name.
pub fn posterior_csv(o: &Calibration) -> Option<String> {
    let post = o.posterior.as_ref()?;
    let fam = families().into_iter().find(|f| f.name == post.family)?;
    let mut t = format!("weight,chi2,{}\n", post.names.join(","));
    for k in 0..post.x.len() {
        let v: Vec<String> = post.values(&fam, k).iter().map(|x| format!("{x:?}")).collect();
        t += &format!("{:?},{:?},{}\n", post.weight[k], post.chi2[k], v.join(","));
    }
    Some(t)
}

fn posterior_json(o: &Calibration) -> Value {
    let Some(post) = &o.posterior else { return Value::Null };
    let fam = families().into_iter().find(|f| f.name == post.family).unwrap();
    json!({
        "method": "tempered likelihood exp(-chi2 / (2 s)), s = max(1, chi2_min/N) * tau (reduced chi-square times the residuals' integrated autocorrelation time), uniform prior on the search coordinates within the bounds, sampled by importance sampling from the Laplace approximation (multivariate t, Pareto-smoothed weights) where its k-hat allows (`sampler` = importance), else by the affine-invariant stretch move (Goodman and Weare; as emcee; `sampler` = chains)",
        "family": post.family,
        "tempering": post.tempering,
        "walkers": post.walkers,
        "steps": post.steps,
        "burn_in": post.burn_in,
        "acceptance": post.acceptance,
        "mixing": post.mixing,
        "sampler": post.method,
        "pareto_k": post.pareto_k,
        "backend": post.backend,
        "precision": post.precision,
        "samples": post.x.len(),
        "params": post.summaries(&fam),
        "correlations": {"names": post.names, "matrix": post.correlations()},
        "ridges": post.ridges_in_words(),
    })
}

pub fn write(dir: &Path, problem: &Problem, o: &Calibration, wall_s: f64) -> Result<Value> {
    std::fs::create_dir_all(dir)?;
    // The runs as they were fitted: moved by their trigger offsets.
    let aligned = problem.with_time_offsets(&o.time_offsets_s).with_mount(o.mount_rad);
    let problem = &aligned;
    let fin = o.final_calibrated();
    write_atomic(&dir.join("soil.toml"), soil_toml(problem, o).as_bytes())?;
    if let Some(csv) = posterior_csv(o) {
        write_atomic(&dir.join("posterior.csv"), csv.as_bytes())?;
    }
    let chosen_effect = o.chosen.map(|i| o.candidates[i].effect.clone());
    let j = json!({
        "series": problem.series.spec.name,
        "vehicle": problem.vehicle.name,
        "baseline": summary(&o.baseline),
        "candidates": o.candidates.iter().map(|c| json!({
            "effect": c.effect,
            "family": c.family,
            "params": params_json(&c.calibrated),
            "rms_roll_rate_radps": c.rms_roll_rate_radps,
            "score": c.delta_bic,
            "score_kind": "tempered gain: (chi2(baseline) - chi2(candidate)) / s - p ln(N / tau), s and tau the baseline's tempering (selection.rs); > 0 pays for its parameter",
            "roll_rate_improvement": c.roll_rate_improvement,
            "systematic_explained": c.systematic_explained,
            "cv_chi2": c.cv_chi2,
            "cv_chi2_baseline": c.cv_chi2_baseline,
            "accepted": c.accepted,
            "stopped_early": c.calibrated.stopped_early,
        })).collect::<Vec<_>>(),
        "chosen_effect": chosen_effect,
        "chosen_family": o.chosen.map(|i| o.candidates[i].family.clone()),
        "final": summary(fin),
        "held_out_outcomes": {"baseline": o.held_out_baseline, "final": o.held_out_final},
        "model_error": o.model_error,
        "adequate": o.adequacy.adequate,
        "adequacy_reasons": o.adequacy.reasons,
        "adequacy": o.adequacy,
        "posterior": posterior_json(o),
        "soil_file": "soil.toml",
        "vehicle_ref": problem.vehicle_ref,
        "runs": problem.series.runs.iter().zip(&o.time_offsets_s).map(|(r, dt)| json!({"id": r.entry.id, "sled_speed_mps": r.entry.sled_speed_mps, "yaw_deg": r.entry.yaw_deg, "rolled_over": r.entry.rolled_over, "trigger_offset_s": dt})).collect::<Vec<_>>(),
        "imu_mount_deg": o.mount_rad.map(f64::to_degrees),
        "imu_mount": "roll, pitch, yaw [deg] of the IMU off the body axes as estimated (nuisance parameters, kept only when they beat a BIC penalty of 3 ln N; 0: none), taken out of the gyro and accelerometer readings before the fit",
        "trigger_offsets": {
            "estimated": o.time_offsets_s.iter().any(|d| *d != 0.0),
            "meaning": format!("each run's time zero as recorded minus the model's (a nuisance parameter per run, searched within +-{} s on the integration step's grid; kept only when it beats a BIC penalty of ln N per run); its samples are compared at t - offset", super::trigger::MAX_OFFSET_S),
        },
        "per_run": o.baseline.fit.runs.iter().zip(&fin.fit.runs).map(|(b, a)| json!({
            "id": b.id,
            "rms_roll_rate_before_radps": b.rms_roll_rate_radps,
            "rms_roll_rate_after_radps": a.rms_roll_rate_radps,
            "rms_roll_rate_whole_run_before_radps": b.rms_roll_rate_whole_radps,
            "rms_roll_rate_whole_run_after_radps": a.rms_roll_rate_whole_radps,
            "peak_roll_error_before_deg": b.peak_roll_sim_deg - b.peak_roll_meas_deg,
            "peak_roll_error_after_deg": a.peak_roll_sim_deg - a.peak_roll_meas_deg,
            "outcome_match_before": outcome_match(b),
            "outcome_match_after": outcome_match(a),
        })).collect::<Vec<_>>(),
        "objective": {
            "weights": "each channel by 1/sigma^2, sigma estimated from the data's second differences (median absolute deviation)",
            "noise_sigma": o.noise_sigma,
            "biases": "one constant bias per channel for the whole series, eliminated in closed form (mean residual)",
            "window": format!("each run from first contact until its measured roll angle reaches {} deg (all of a run that never does); the rollover outcome is a constraint", problem.window_roll_deg),
            "acceptance": format!("BIC better than the baseline's, at least {:.0}% less RMS roll-rate error and half of its part above the noise removed, or fewer outcome mismatches, no more outcome mismatches, and (2+ runs) a better leave-one-run-out prediction than the baseline", MIN_ROLL_RATE_IMPROVEMENT * 100.0),
        },
        "budget": o.budget,
        "stage_times": o.stage_times,
        "dropped_at_re_decision": o.dropped_at_re_decision,
        "wall_s": wall_s,
        "backend": o.backend,
    });
    write_atomic(&dir.join("report.json"), serde_json::to_string_pretty(&j)?.as_bytes())?;
    // Pictures per run.
    let before = problem.simulate_all(&o.baseline.candidate);
    let after = problem.simulate_all(&fin.candidate);
    let mut images = vec![];
    for (k, run) in problem.series.runs.iter().enumerate() {
        let n = problem.all_lens[k];
        let t = &run.t_s[..n];
        let meas =
            |c: usize| t.iter().zip(&run.channels[c]).filter_map(|(t, v)| v.map(|v| (*t, v - fin.fit.biases[c]))).collect::<Vec<_>>();
        let sim = |s: &super::objective::Simulated, c: usize| t.iter().zip(&s.channels[c]).map(|(t, v)| (*t, *v)).collect::<Vec<_>>();
        let label_after = chosen_effect.clone().map(|e| format!("with {e}")).unwrap_or_else(|| "final (= baseline)".into());
        let mut roll = vec![
            Series { name: "baseline".into(), points: t.iter().zip(&before[k].roll_deg).map(|(t, v)| (*t, *v)).collect() },
            Series { name: label_after.clone(), points: t.iter().zip(&after[k].roll_deg).map(|(t, v)| (*t, *v)).collect() },
        ];
        if let Some(r) = &run.roll_deg {
            roll.insert(
                0,
                Series { name: "measured (video)".into(), points: t.iter().zip(r).filter_map(|(t, v)| v.map(|v| (*t, v))).collect() },
            );
        }
        let panels = [
            Panel {
                y_label: "roll rate [rad/s]".into(),
                series: vec![
                    Series { name: "measured (bias removed)".into(), points: meas(0) },
                    Series { name: "baseline".into(), points: sim(&before[k], 0) },
                    Series { name: label_after.clone(), points: sim(&after[k], 0) },
                ],
                marks: vec![],
                x_label: None,
            },
            Panel {
                y_label: "lateral acc. [m/s^2]".into(),
                series: vec![
                    Series { name: "measured (bias removed)".into(), points: meas(4) },
                    Series { name: "baseline".into(), points: sim(&before[k], 4) },
                    Series { name: label_after.clone(), points: sim(&after[k], 4) },
                ],
                marks: vec![],
                x_label: None,
            },
            Panel {
                y_label: "roll angle [deg]".into(),
                series: roll,
                marks: vec![(problem.window_roll_deg, "end of compared window".into())],
                x_label: None,
            },
        ];
        let name = format!("run-{}.png", run.entry.id);
        let title = format!(
            "{}: run {} ({:.2} m/s, yaw {} deg)",
            problem.series.spec.name, run.entry.id, run.entry.sled_speed_mps, run.entry.yaw_deg
        );
        with_atomic_path(&dir.join(&name), |p| stacked_panels(p, &title, "time [s]", &panels))?;
        images.push(name);
    }
    // The text report.
    use std::fmt::Write;
    let mut md = String::new();
    writeln!(
        md,
        "# Calibration of `{}` ({} runs, vehicle {})\n",
        problem.series.spec.name,
        problem.series.runs.len(),
        problem.vehicle.name
    )?;
    fit_for_prediction(&mut md, o)?;
    match o.chosen {
        Some(i) => {
            let c = &o.candidates[i];
            writeln!(md, "**The residual of the paper's soil model is traced to: {}** (`{}`).\n", c.words, c.effect)?;
            writeln!(md, "Adding it cuts the RMS roll-rate error from {:.4} to {:.4} rad/s ({:.0}% less).\n", rms_roll_rate(&o.baseline), c.rms_roll_rate_radps, 100.0 * c.roll_rate_improvement)?;
        }
        None => writeln!(md, "**No candidate effect explains the residual**: the baseline soil model stays (none cut the RMS roll-rate error by {:.0}% with a better BIC, as many rollover outcomes matched and a better prediction of held-out runs).\n", MIN_ROLL_RATE_IMPROVEMENT * 100.0)?,
    }
    if o.time_offsets_s.iter().any(|d| *d != 0.0) {
        writeln!(md, "**Trigger offsets estimated**: the recorded time zero of these runs is off from the moment the vehicle meets the soil; each run was compared at t - offset (a nuisance parameter per run):\n")?;
        for (r, dt) in problem.series.runs.iter().zip(&o.time_offsets_s) {
            writeln!(
                md,
                "- `{}`: {:+.2} ms ({})",
                r.entry.id,
                dt * 1e3,
                if *dt > 0.0 {
                    "the recording starts late"
                } else if *dt < 0.0 {
                    "the recording starts early"
                } else {
                    "none"
                }
            )?;
        }
        writeln!(md)?;
    }
    if o.mount_rad.iter().any(|a| *a != 0.0) {
        let d = o.mount_rad.map(f64::to_degrees);
        writeln!(md, "**IMU mount estimated**: the sensor sits {:+.2} deg in roll, {:+.2} deg in pitch and {:+.2} deg in yaw off the body axes; its readings were turned back by that before the fit.\n", d[0], d[1], d[2])?;
    }
    let mut not_kept = vec![];
    if o.time_offsets_s.iter().all(|d| *d == 0.0) {
        not_kept.push("trigger offsets (one per run, within +-25 ms)");
    }
    if o.mount_rad.iter().all(|a| *a == 0.0) {
        not_kept.push("IMU mount angles (roll, pitch, yaw)");
    }
    if !not_kept.is_empty() {
        writeln!(
            md,
            "Looked for and not kept (they did not pay for themselves: chi2 saved in units of the tempering, against p ln(N / tau)): {}.\n",
            not_kept.join("; ")
        )?;
    }
    if let Some(e) = &o.dropped_at_re_decision {
        writeln!(md, "`{e}` was chosen first, then dropped: with the nuisance parameters decided again with it, it no longer passed the acceptance rule.\n")?;
    }
    writeln!(md, "## Error before and after\n")?;
    writeln!(md, "| run | RMS roll rate before [rad/s] | after | peak roll error before [deg] | after | outcome match before | after |")?;
    writeln!(md, "| --- | --- | --- | --- | --- | --- | --- |")?;
    for (b, a) in o.baseline.fit.runs.iter().zip(&fin.fit.runs) {
        let pe = |r: &RunFit| format!("{:+.1}", r.peak_roll_sim_deg - r.peak_roll_meas_deg);
        let om = |r: &RunFit| match outcome_match(r) {
            Some(true) => "yes",
            Some(false) => "NO",
            None => "-",
        };
        writeln!(
            md,
            "| {} | {:.4} | {:.4} | {} | {} | {} | {} |",
            b.id,
            b.rms_roll_rate_radps,
            a.rms_roll_rate_radps,
            pe(b),
            pe(a),
            om(b),
            om(a)
        )?;
    }
    writeln!(
        md,
        "| all | {:.4} | {:.4} | | | {} | {} |\n",
        rms_roll_rate(&o.baseline),
        rms_roll_rate(fin),
        outcome_matches(&o.baseline.fit),
        outcome_matches(&fin.fit)
    )?;
    writeln!(md, "## Candidates\n")?;
    writeln!(md, "| effect | what it is | RMS roll rate [rad/s] | less error | of the error above noise | BIC gain | accepted |")?;
    writeln!(md, "| --- | --- | --- | --- | --- | --- | --- |")?;
    for c in &o.candidates {
        writeln!(
            md,
            "| {} | {} | {:.4} | {:.0}% | {:.0}% | {:.1} | {} |",
            c.effect,
            c.words,
            c.rms_roll_rate_radps,
            100.0 * c.roll_rate_improvement,
            100.0 * c.systematic_explained,
            c.delta_bic,
            if c.accepted { "yes" } else { "no" }
        )?;
    }
    if !o.held_out_final.is_empty() {
        writeln!(md, "\n## Predicting runs it has not seen\n")?;
        writeln!(md, "Each run held out in turn: the model calibrated on the other runs predicts its rollover outcome (P over the posterior of the other runs: the all-runs posterior reweighted without the run's likelihood, the weights Pareto-smoothed, where their k-hat is below the threshold and they leave 50 effective samples or more, else a chain of the fold's own).\n")?;
        writeln!(md, "| run | measured | baseline predicts | final predicts | final P(rollover) |")?;
        writeln!(md, "| --- | --- | --- | --- | --- |")?;
        let yn = |b: Option<bool>| match b {
            Some(true) => "rollover",
            Some(false) => "no rollover",
            None => "-",
        };
        for (b, f) in o.held_out_baseline.iter().zip(&o.held_out_final) {
            let p = f
                .p_rollover
                .map(|p| {
                    let k = f.pareto_k.map(|k| format!(", k-hat {k:.2}")).unwrap_or_default();
                    format!("{p:.2} ({:.0} samples, {}{k})", f.p_samples.unwrap_or(0.0), f.p_from.as_deref().unwrap_or("-"))
                })
                .unwrap_or_else(|| "-".into());
            writeln!(
                md,
                "| {} | {} | {} | {} | {} |",
                f.id,
                yn(f.measured_rolled_over),
                yn(b.predicted_rolled_over),
                yn(f.predicted_rolled_over),
                p
            )?;
        }
    }
    if let Some(post) = &o.posterior {
        let fam = families().into_iter().find(|f| f.name == post.family).unwrap();
        let t = &post.tempering;
        writeln!(md, "\n## Uncertainty (posterior.csv)\n")?;
        writeln!(
            md,
            "The likelihood is tempered for model error: chi2 is divided by s = max(1, chi2/N) x tau = {:.2} x {:.1} = {:.1} (the residual's variance in units of the sensor noise's, times its autocorrelation time in samples), so that the posterior is as wide as the misfit and the correlated residuals warrant. A correct model with white noise would give s = 1.\n",
            t.chi2_per_sample.max(1.0),
            t.tau_samples,
            t.scale,
        )?;
        let m = &post.mixing;
        let k_hat = post.pareto_k.map_or("-".to_string(), |k| format!("{k:.2}"));
        if post.method == "importance" {
            writeln!(
                md,
                "Sampled by importance sampling from the Laplace approximation: {} draws of a multivariate t around the optimum with the Gauss-Newton covariance times s, weighted by tempered posterior over proposal and Pareto-smoothed (k-hat {k_hat}, at most {:.2}: the draws stand for the posterior), {:.0} effective draws, resampled to {} equal-weight samples.\n",
                post.x.len(),
                super::psis::k_threshold(post.x.len()),
                m.ess.first().copied().unwrap_or(0.0),
                post.x.len()
            )?;
        } else {
            writeln!(
                md,
                "Sampled by an ensemble of {} walkers (acceptance {:.2}), {} samples kept{}.\n",
                post.walkers,
                post.acceptance,
                post.x.len(),
                post.pareto_k.map_or(String::new(), |k| format!(" (importance sampling from the Laplace approximation was tried first: k-hat {k:.2}, or too few effective draws, said it does not stand for this posterior)"))
            )?;
            if m.mixed {
                writeln!(
                    md,
                    "The chains have mixed: {} kept steps, at least {} autocorrelation times, R-hat below {}.\n",
                    m.kept_steps,
                    super::posterior::MIXED_TAUS,
                    super::posterior::MAX_R_HAT
                )?;
            } else {
                let tau = m.tau_steps.iter().cloned().fold(0.0, f64::max);
                writeln!(md, "**The chains have not mixed**: {} kept steps are {:.1} autocorrelation times (tau up to {tau:.1} steps; {} are needed) or an R-hat is {} or more: the intervals are indicative, not converged (more `--mcmc-steps`).\n", m.kept_steps, m.kept_steps as f64 / tau.max(1e-9), super::posterior::MIXED_TAUS, super::posterior::MAX_R_HAT)?;
            }
        }
        if let Some(pr) = &post.precision {
            writeln!(md, "{}\n", precision_in_words(pr))?;
        }
        if post.method == "importance" {
            writeln!(md, "| parameter | mean | sd | 5 % | median | 95 % |")?;
            writeln!(md, "| --- | --- | --- | --- | --- | --- |")?;
            for p in post.summaries(&fam) {
                writeln!(md, "| `{}` | {:.4e} | {:.2e} | {:.4e} | {:.4e} | {:.4e} |", p.name, p.mean, p.sd, p.p05, p.median, p.p95)?;
            }
        } else {
            writeln!(md, "| parameter | mean | sd | 5 % | median | 95 % | tau [steps] | ESS | R-hat |")?;
            writeln!(md, "| --- | --- | --- | --- | --- | --- | --- | --- | --- |")?;
            for (i, p) in post.summaries(&fam).iter().enumerate() {
                writeln!(
                    md,
                    "| `{}` | {:.4e} | {:.2e} | {:.4e} | {:.4e} | {:.4e} | {:.1} | {:.0} | {:.3} |",
                    p.name, p.mean, p.sd, p.p05, p.median, p.p95, m.tau_steps[i], m.ess[i], m.r_hat[i]
                )?;
            }
        }
        let ridges = post.ridges_in_words();
        if ridges.is_empty() {
            writeln!(md, "\nNo two parameters are strongly correlated (all |r| < 0.7).")?;
        } else {
            writeln!(md)?;
            for r in ridges {
                writeln!(md, "- {r}.")?;
            }
        }
    }
    writeln!(md, "\n## Parameters\n")?;
    for (name, c) in [("baseline", &o.baseline), ("final", fin)] {
        writeln!(md, "- {name}: {}", serde_json::to_string(&params_json(c))?)?;
    }
    writeln!(
        md,
        "\nObjective: weighted least squares over all six IMU channels (and the video roll angle, if any) of all runs, each from first contact until its measured roll angle reaches {} deg (the trip phase; beyond it the timing of a near-threshold rollover, not the soil, dominates the residual, so the rollover outcome is matched instead); weights 1/sigma^2 with sigma from the data's second differences ({:?}); one bias per channel for the series, solved in closed form. The RMS errors above are over that window. Uncertainties: the final model's from the tempered posterior (above), the baseline's from Gauss-Newton at its optimum (white-noise weights: too small under model error). {:.1} s; populations evaluated on {}.\n",
        problem.window_roll_deg,
        o.noise_sigma.map(|s| (s * 1e4).round() / 1e4),
        wall_s,
        o.backend
    )?;
    for i in &images {
        writeln!(md, "![{i}]({i})\n")?;
    }
    writeln!(md, "\n## Time per stage\n")?;
    writeln!(md, "| stage | wall [s] |")?;
    writeln!(md, "| --- | --- |")?;
    for t in &o.stage_times {
        writeln!(md, "| {} | {:.1} |", t.stage, t.wall_s)?;
        if t.stage == "baseline" && !o.baseline.phase_s.is_empty() {
            let parts: Vec<String> = o.baseline.phase_s.iter().map(|(n, s)| format!("{n} {s:.1}")).collect();
            writeln!(md, "| - its search | {} |", parts.join(", "))?;
        }
        if t.stage == "effect search" {
            // Each family's share, by the search's phases.
            for c in &o.candidates {
                let ph = &c.calibrated.phase_s;
                let parts: Vec<String> = ph.iter().map(|(n, s)| format!("{n} {s:.1}")).collect();
                let whole: f64 = ph.iter().map(|p| p.1).sum();
                writeln!(md, "| - {} | {whole:.1} ({}) |", c.effect, parts.join(", "))?;
            }
        }
    }
    writeln!(md, "| whole calibration (up to the report) | {wall_s:.1} |")?;
    write_atomic(&dir.join("report.md"), md.as_bytes())?;
    Ok(j)
}

/// report.md's first section: what a user acts on. Whether the model is fit
/// for predicting rollover and why not, its error on the critical speed in
/// km/h (each run's speed-equivalent error), the held-out outcomes, then the
/// residual's diagnosis (per-channel chi2/N and correlation time).
fn fit_for_prediction(md: &mut String, o: &Calibration) -> std::fmt::Result {
    use std::fmt::Write;
    let a = &o.adequacy;
    writeln!(md, "## Fit for prediction\n")?;
    if a.adequate {
        writeln!(md, "**Adequate for predicting rollover**: every measured and held-out outcome reproduced, no parameter at a search bound, model error within {} km/h.\n", super::adequacy::MODEL_ERROR_TOLERANCE_KMH)?;
    } else {
        writeln!(
            md,
            "**Not adequate for predicting rollover as it stands** (predictions carry the model error below; read them as such):\n"
        )?;
        for r in &a.reasons {
            writeln!(md, "- {r}")?;
        }
        writeln!(md)?;
    }
    if let Some(m) = &o.model_error {
        writeln!(
            md,
            "**Model error on the critical speed: +-{:.2} km/h** (90 %: +-{:.2} km/h, Student t with {} degrees of freedom; {}). `rollmap predict` and posterior studies widen their intervals by it.\n",
            m.vcrit_sd_mps * 3.6,
            m.half_width_90_mps() * 3.6,
            m.dof,
            if m.kind == "held_out" { "each run predicted by the model calibrated on the other runs" } else { "one or two runs: each run's shift under the all-runs model, an optimistic figure" }
        )?;
        writeln!(
            md,
            "| run | sled speed [km/h] | yaw [deg] | speed at which the model reproduces it best [km/h] | speed-equivalent error [km/h] | its own noise [km/h] |"
        )?;
        writeln!(md, "| --- | --- | --- | --- | --- | --- |")?;
        for r in &m.runs {
            writeln!(
                md,
                "| {} | {:.2} | {} | {:.2} | {:+.2}{} | {:.2} |",
                r.id,
                r.sled_speed_mps * 3.6,
                r.yaw_deg,
                (r.sled_speed_mps + r.shift_mps) * 3.6,
                r.shift_mps * 3.6,
                if r.at_limit { " (at the search limit)" } else { "" },
                r.noise_mps * 3.6
            )?;
        }
        writeln!(md, "\n(A run's error counts less its own noise: the roll angle's measurement noise over how fast its peak roll, or its time to 45 deg, changes with the speed, and, for a held-out run, the spread of its error over the uncertainty of the soil calibrated on the other runs; a run far below its threshold, whose peak roll hardly depends on the speed, or one the other runs' soil cannot predict, says little.)\n")?;
    }
    if !o.held_out_final.is_empty() {
        let hit = o
            .held_out_final
            .iter()
            .filter(|h| matches!((h.measured_rolled_over, h.predicted_rolled_over), (Some(m), Some(p)) if m == p))
            .count();
        writeln!(
            md,
            "Held-out outcomes: {hit} of {} runs predicted right by the model calibrated on the other runs{}.\n",
            o.held_out_final.len(),
            if a.held_out_misses.is_empty() { String::new() } else { format!(" (missed: {})", a.held_out_misses.join(", ")) }
        )?;
    }
    if !a.channels.is_empty() {
        writeln!(md, "Residual diagnosis (final model, compared window): chi2/N 1 and correlation time 1 sample mean the residual is the sensor's white noise.\n")?;
        writeln!(md, "| channel | chi2/N | correlation time [samples] |")?;
        writeln!(md, "| --- | --- | --- |")?;
        for c in &a.channels {
            writeln!(md, "| {} | {:.2} | {:.1} |", c.channel, c.chi2_per_sample, c.tau_samples)?;
        }
        writeln!(md)?;
    }
    for d in &a.diagnosis {
        writeln!(md, "- {d}")?;
    }
    if !a.diagnosis.is_empty() {
        writeln!(md)?;
    }
    Ok(())
}

/// What the GPU's f32 chi2 were found worth for the posterior, in a sentence.
fn precision_in_words(pr: &super::posterior::Precision) -> String {
    use super::posterior::{CORRECTABLE_LOG_LIK_SD, NEGLIGIBLE_LOG_LIK_SD};
    if pr.points == 0 {
        return "Precision of the GPU residual kernel: no Laplace approximation to probe it with; the CPU reference in f64 evaluated every walker.".into();
    }
    let probe = format!(
        "at {} draws near the optimum its f32 chi2 err by sd {:.2} in the tempered log-likelihood (at most {NEGLIGIBLE_LOG_LIK_SD} is negligible, up to {CORRECTABLE_LOG_LIK_SD} correctable by reweighting)",
        pr.points, pr.all_gpu_sd
    );
    let split = if pr.cpu_runs.is_empty() || pr.decision == "f64" {
        String::new()
    } else {
        format!("; with run(s) {} on the CPU reference in f64, the least precise, by {:.2}", pr.cpu_runs.join(", "), pr.log_lik_sd)
    };
    let what = match (pr.decision.as_str(), pr.pareto_k) {
        ("f32", _) => "the walkers' chi2 are the GPU's as they are".to_string(),
        ("f64", Some(k)) => format!(
            "the f64 reweighting of the GPU's samples was refused (k-hat {k:.2}, {:.0} effective): the CPU reference in f64 evaluated every walker",
            pr.ess.unwrap_or(0.0)
        ),
        ("f64", None) => "the CPU reference in f64 evaluated every walker".to_string(),
        (_, k) => format!(
            "the GPU's samples were reweighted to the f64 posterior (a thinned share re-evaluated in f64; k-hat {}, {:.0} effective), their chi2 the f64 ones",
            k.map_or("-".to_string(), |k| format!("{k:.2}")),
            pr.ess.unwrap_or(0.0)
        ),
    };
    format!("Precision of the GPU residual kernel: {probe}{split}; {what}.")
}
