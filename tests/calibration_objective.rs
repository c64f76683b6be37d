//! The calibration objective on a synthetic series with known truth: the
//! noise levels estimated from the data are the generator's, and the true soil
//! fits to the noise level (chi-square per sample about 1), a wrong one does not.

mod common;
use rollmap::calibrate::objective::{Candidate, Problem, WINDOW_ROLL_DEG};
use rollmap::io::SoilFile;
use rollmap::measured::series::Series;
use rollmap::measured::synth::write_series;

#[test]
fn the_true_soil_fits_to_the_noise_level_and_the_noise_is_estimated_from_the_data() {
    let tmp = tempfile::tempdir().unwrap();
    let soil = common::sandbed();
    let runs = vec![("v24".into(), 24.0 / 3.6, 0.0), ("v20".into(), 20.0 / 3.6, 0.0)];
    let spec = common::synth_spec("truth", soil.clone(), runs, 9);
    let bias = write_series(&spec, tmp.path()).unwrap();
    let s = Series::load(tmp.path()).unwrap();
    let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap();
    for c in 0..6 {
        let want = if c < 3 { 0.02 } else { 0.15 };
        assert!((p.sigma[c] / want - 1.0).abs() < 0.15, "channel {c}: sigma {} vs {want}", p.sigma[c]);
    }
    assert!((p.sigma_roll.unwrap() / 0.5 - 1.0).abs() < 0.15);
    let truth = Candidate { c_s_npm: soil.c_s_npm, d_s_nspm: soil.d_s_nspm, mu_sn: soil.mu_sn, effects: Default::default() };
    let f = p.assess(&truth);
    let chi2 = f.objective / f.samples as f64;
    println!("true soil: chi2 per sample {chi2:.3}; biases {:?} (drawn {bias:?})", f.biases);
    assert!((0.8..1.25).contains(&chi2), "chi2/N at the truth: {chi2}");
    for (c, (got, drawn)) in f.biases.iter().zip(bias).enumerate() {
        // The closed-form bias recovers the drawn one to a few per cent of the noise.
        let tol = if c < 3 { 0.002 } else { 0.015 };
        assert!((got - drawn).abs() < tol, "bias {c}: {got} vs {drawn}");
    }
    assert!(f.runs.iter().all(|r| r.measured_rolled_over.is_some() && r.measured_rolled_over == r.simulated_rolled_over), "{:?}", f.runs);
    let wrong = p.fit(&Candidate { mu_sn: soil.mu_sn * 1.3, ..truth });
    assert!(wrong.objective > 10.0 * f.objective, "a 30% wrong shear number must fit much worse");
}

/// Each run's share of the objective (what leaving it out takes away,
/// calibrate::held_out): the run's own residuals about the biases of all
/// runs, computed apart on the run alone; the shares add up to the objective.
#[test]
fn the_objective_splits_into_the_runs_shares() {
    let tmp = tempfile::tempdir().unwrap();
    let soil = common::sandbed();
    let runs = vec![("v24".into(), 24.0 / 3.6, 0.0), ("v20".into(), 20.0 / 3.6, 0.0), ("v22y30".into(), 22.0 / 3.6, 30.0)];
    write_series(&common::synth_spec("shares", soil.clone(), runs, 5), tmp.path()).unwrap();
    let s = Series::load(tmp.path()).unwrap();
    let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap();
    let truth = Candidate { c_s_npm: soil.c_s_npm, d_s_nspm: soil.d_s_nspm, mu_sn: soil.mu_sn, effects: Default::default() };
    let cands = [truth, Candidate { mu_sn: soil.mu_sn * 1.2, ..truth }];
    let by_run = p.objectives_by_run(&cands, &rollmap::engine::Backend::Cpu { f64: true }).unwrap();
    for (c, shares) in cands.iter().zip(&by_run) {
        let fit = p.fit(c);
        let total: f64 = shares.iter().sum();
        assert!((total / fit.objective - 1.0).abs() < 1e-12, "shares add up to {total}, the objective is {}", fit.objective);
        for (k, &run) in p.runs.iter().enumerate() {
            let alone = p.subset(&[run]).fit_with_biases(c, &fit.biases).objective;
            println!("candidate mu_sn {}: run {run} share {:.2}, alone {alone:.2}", c.mu_sn, shares[k]);
            assert!((shares[k] / alone - 1.0).abs() < 1e-9, "run {run}: share {} vs its own residuals {alone}", shares[k]);
        }
    }
}

/// The model error's speed shift (calibrate::model_error) at the truth of a
/// series with velocity shear, where both runs roll over (and the records
/// end soon after): each run needs no shift beyond its own noise. A run
/// reproduced to the sample has a timing margin of exactly 0, which the
/// shift search once took for "never crosses" and answered with its +30 %
/// limit (+7.2 km/h on the 24 km/h run: a model error of +-5 km/h on the
/// generator's own model).
#[test]
fn rollover_runs_the_model_reproduces_need_no_speed_shift() {
    let tmp = tempfile::tempdir().unwrap();
    let mut soil = common::sandbed();
    soil.effects.apply("velocity_shear:k_v_spm=0.3").unwrap();
    let runs = vec![("v24".into(), 24.0 / 3.6, 0.0), ("v20".into(), 20.0 / 3.6, 0.0)];
    write_series(&common::synth_spec("both-roll", soil.clone(), runs, 3), tmp.path()).unwrap();
    let s = Series::load(tmp.path()).unwrap();
    let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap();
    let truth = Candidate { c_s_npm: soil.c_s_npm, d_s_nspm: soil.d_s_nspm, mu_sn: soil.mu_sn, effects: soil.effects };
    for k in 0..2 {
        assert_eq!(s.runs[k].entry.rolled_over, Some(true), "run {k} should roll over with this soil");
        let (shift, at_limit, noise) = rollmap::calibrate::model_error::best_speed_shift(&p, k, &truth);
        println!("run {k}: shift {shift:.3} m/s (noise {noise:.3}), at the limit {at_limit}");
        assert!(!at_limit && shift.abs() <= (3.0 * noise).max(0.05), "run {k}: the truth needs a shift of {shift:.3} m/s");
    }
}

/// The tire-relaxation pair (24 and 20 km/h at yaw 0; neither rolls over)
/// of noise seed `seed`, its video roll column (the last) dropped unless
/// `video`: the series, the generator's soil and the biases drawn.
fn tire_relaxation_pair(seed: u64, video: bool) -> (tempfile::TempDir, Series, SoilFile, [f64; 6]) {
    let mut soil = common::sandbed();
    soil.effects.apply("tire_relaxation:c_patch_npm=3000,d_patch_nspm=20").unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let runs = vec![("v24".into(), 24.0 / 3.6, 0.0), ("v20".into(), 20.0 / 3.6, 0.0)];
    let bias = write_series(&common::synth_spec("tire-relaxation-pair", soil.clone(), runs, seed), tmp.path()).unwrap();
    if !video {
        drop_video(tmp.path(), &["v24.csv", "v20.csv"]);
    }
    let s = Series::load(tmp.path()).unwrap();
    assert_eq!(s.runs.iter().all(|r| r.roll_deg.is_some()), video, "the video column as asked");
    (tmp, s, soil, bias)
}

/// Drops the video roll column (the last) of the run files `files` in `dir`.
fn drop_video(dir: &std::path::Path, files: &[&str]) {
    for f in files {
        let path = dir.join(f);
        let text = std::fs::read_to_string(&path).unwrap();
        let kept: Vec<&str> = text.lines().map(|l| &l[..l.rfind(',').unwrap()]).collect();
        std::fs::write(&path, kept.join("\n") + "\n").unwrap();
    }
}

fn truth_of(soil: &SoilFile) -> Candidate {
    Candidate { c_s_npm: soil.c_s_npm, d_s_nspm: soil.d_s_nspm, mu_sn: soil.mu_sn, effects: soil.effects }
}

/// The speed shift's noise is the shift's spread: at the generator's own
/// soil, runs that do not roll over (the peak-roll margin) need shifts of
/// about their noise, over six seeds of the tire-relaxation pair (12 runs):
/// mean (shift / noise)^2 within the 95 % range of chi2 with 12 degrees of
/// freedom over 12. (Seed 7 makes the shipped example: its two runs need
/// -2.0 and +1.6 times their noise, which a 2-run series reads as model error.)
#[test]
fn the_shifts_noise_is_their_spread_at_the_generators_soil() {
    let mut z = vec![];
    for seed in 7..13 {
        let (_tmp, s, soil, _) = tire_relaxation_pair(seed, true);
        let truth = truth_of(&soil);
        let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap();
        for k in 0..2 {
            assert_eq!(s.runs[k].entry.rolled_over, Some(false), "seed {seed}, run {k}: a peak-roll margin is wanted");
            let (shift, at_limit, noise) = rollmap::calibrate::model_error::best_speed_shift(&p, k, &truth);
            assert!(!at_limit && noise.is_finite() && noise > 0.0, "seed {seed}, run {k}: shift {shift} noise {noise}");
            z.push(shift / noise);
        }
    }
    let mean_z2 = z.iter().map(|v| v * v).sum::<f64>() / z.len() as f64;
    println!("shift / noise at the generator's soil: {z:.2?}; mean square {mean_z2:.2}");
    assert!((0.37..=1.95).contains(&mean_z2), "mean (shift / noise)^2 = {mean_z2:.2}: the noise is not the shifts' spread");
}

/// Without a video channel the measured roll angle is the integrated gyro,
/// whose bias is a ramp: the shifts at the generator's own soil must not
/// read it as a speed error (model_error.rs `roll_rate_bias`). The same six
/// seeds as above with the video column dropped: with the bias in the
/// integral the shifts were up to 11 noise sds (mean square 29); with it
/// taken out, within chi2's 95 % range at most (about 0.3 on these six
/// seeds; over 30 others the margin's noise model holds, next test).
#[test]
fn imu_only_shifts_need_the_gyro_bias_out() {
    let mut z = vec![];
    for seed in 7..13 {
        let (_tmp, s, soil, bias) = tire_relaxation_pair(seed, false);
        let truth = truth_of(&soil);
        let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap();
        for k in 0..2 {
            let (shift, at_limit, noise) = rollmap::calibrate::model_error::best_speed_shift(&p, k, &truth);
            println!("seed {seed}, run {k}, gyro bias {:+.4} rad/s: shift {shift:+.3} m/s, noise {noise:.3}", bias[0]);
            assert!(!at_limit && noise.is_finite() && noise > 0.0, "seed {seed}, run {k}: shift {shift} noise {noise}");
            z.push(shift / noise);
        }
    }
    let mean_z2 = z.iter().map(|v| v * v).sum::<f64>() / z.len() as f64;
    println!("shift / noise, IMU only: {z:.2?}; mean square {mean_z2:.2}");
    assert!(mean_z2 <= 1.95, "mean (shift / noise)^2 = {mean_z2:.2}: the gyro bias reads as a speed error");
}

/// The outcome margin's noise model (model_error.rs `noisy_peak`, the
/// video's white noise or the integrated gyro's random walk, the gyro's
/// bias taken out) against the margin's spread over 30 seeds of the
/// tire-relaxation pair at the generator's own soil: unbiased (mean within
/// 3 standard errors of 0) and its modelled sd within 0.7 to 1.4 of the
/// spread (30 draws give the spread to about 13 %).
#[test]
fn the_margins_noise_model_is_its_spread_over_seeds() {
    for video in [true, false] {
        margins_against_their_spread(&format!("peak, video {video}"), false, |seed| tire_relaxation_pair(seed, video));
    }
}

/// The same for runs that roll over, whose margin is the time to
/// TIMING_ROLL_DEG (model_error.rs `noisy_crossing`): a pair at 24 and 27
/// km/h, yaw 0, on the sand bed, both rolling over. The recorded roll angle
/// first reaches 45 deg early, when its noise lifts it there (at 0.2 deg/ms
/// and 0.5 deg of video noise, a few samples early), so a crossing of the
/// noise-free simulation biases the margin, and one sample interval is not
/// its spread (before `noisy_crossing`: run 0's margin -1.97 ms, 5.5
/// standard errors, its noise taken as 1.0 ms against a spread of 1.96).
/// With the video only: without it the measured angle is the integrated
/// gyro, whose random walk at 0.8 s is some 0.03 deg, and every seed's
/// crossing falls on the same sample.
#[test]
fn the_timing_margins_noise_model_is_its_spread_over_seeds() {
    margins_against_their_spread("crossing, video true", true, |seed| {
        let soil = common::sandbed();
        let tmp = tempfile::tempdir().unwrap();
        let runs = vec![("v24".into(), 24.0 / 3.6, 0.0), ("v27".into(), 27.0 / 3.6, 0.0)];
        let bias = write_series(&common::synth_spec("rolling-pair", soil.clone(), runs, seed), tmp.path()).unwrap();
        let s = Series::load(tmp.path()).unwrap();
        (tmp, s, soil, bias)
    });
}

/// Over seeds 100-129 of `pair` (a two-run series, its generator's soil):
/// each run's outcome margin at that soil unbiased and its modelled noise
/// the margins' spread.
fn margins_against_their_spread(what: &str, rolled: bool, pair: impl Fn(u64) -> (tempfile::TempDir, Series, SoilFile, [f64; 6])) {
    use rollmap::calibrate::model_error::{outcome_margin_and_noise, roll_rate_bias};
    use rollmap::calibrate::objective::measured_roll_deg_less;
    const SEEDS: u64 = 30;
    let (mut margins, mut noises): ([Vec<f64>; 2], [Vec<f64>; 2]) = Default::default();
    for seed in 100..100 + SEEDS {
        let (_tmp, s, soil, _) = pair(seed);
        let sp = rollmap::physics::soil::SoilParams::<f64>::from_file(&truth_of(&soil).soil(soil.v_eps_mps));
        let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap();
        for k in 0..2 {
            assert_eq!(s.runs[k].entry.rolled_over, Some(rolled), "{what}, seed {seed}, run {k}: rolled over as meant");
            let measured = measured_roll_deg_less(&s.runs[k], roll_rate_bias(&p, k, &sp));
            let (g, noise) = outcome_margin_and_noise(&p, k, &sp, s.runs[k].entry.sled_speed_mps, &measured, rolled);
            margins[k].push(g);
            noises[k].push(noise);
        }
    }
    for k in 0..2 {
        let n = SEEDS as f64;
        let mean = margins[k].iter().sum::<f64>() / n;
        let spread = rollmap::calibrate::posterior::sd(&margins[k]);
        let modelled = noises[k].iter().sum::<f64>() / n;
        println!("{what}, run {k}: margin {mean:+.5}, spread {spread:.5}, modelled noise {modelled:.5}");
        assert!(mean.abs() <= 3.0 * spread / n.sqrt(), "{what}, run {k}: margin {mean:+.5} is biased (spread {spread:.5})");
        assert!((0.7..=1.4).contains(&(modelled / spread)), "{what}, run {k}: noise {modelled:.5} vs spread {spread:.5}");
    }
}

/// The effect search's descent with a chi2 to beat (least_squares.rs
/// `levenberg_marquardt_towards`): from a start 10 % off in mu_SN it gives up
/// on a target below anything reachable (half the minimum) after a few
/// iterations, and does not give up on one near_target down from the start,
/// which it reaches.
#[test]
fn the_descent_gives_up_only_on_a_target_out_of_reach() {
    use rollmap::calibrate::least_squares::{levenberg_marquardt, levenberg_marquardt_towards};
    use rollmap::calibrate::space::{families, unit_of};
    let tmp = tempfile::tempdir().unwrap();
    let soil = common::sandbed();
    let runs = vec![("v24".into(), 24.0 / 3.6, 0.0), ("v20".into(), 20.0 / 3.6, 0.0)];
    write_series(&common::synth_spec("descent", soil.clone(), runs, 9), tmp.path()).unwrap();
    let s = Series::load(tmp.path()).unwrap();
    let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap();
    let base = families().into_iter().find(|f| f.name == "baseline").unwrap();
    let u0 = unit_of(&base, &[soil.c_s_npm, soil.d_s_nspm, soil.mu_sn * 1.1]);
    let start = p.fit(&base.candidate(&base.at_unit(&u0))).objective;
    let full = levenberg_marquardt(&p, &base, &u0);
    let (far, gave_up_far) = levenberg_marquardt_towards(&p, &base, &u0, 0.5 * full.chi2);
    let near_target = 1.5 * full.chi2;
    let (near, gave_up_near) = levenberg_marquardt_towards(&p, &base, &u0, near_target);
    println!(
        "start chi2 {start:.1}; full descent {:.1} ({} simulations); target {:.1}: gave up {gave_up_far} after {} at {:.1}; target {near_target:.1}: gave up {gave_up_near}, {:.1} ({} simulations)",
        full.chi2,
        full.evaluations,
        0.5 * full.chi2,
        far.evaluations,
        far.chi2,
        near.chi2,
        near.evaluations
    );
    assert!(start > 2.0 * full.chi2, "the start must be well above the minimum: {start} vs {}", full.chi2);
    assert!(
        gave_up_far && far.evaluations < full.evaluations,
        "an unreachable target: gave up {gave_up_far}, {} simulations",
        far.evaluations
    );
    assert!(!gave_up_near && near.chi2 <= near_target, "a reachable target: gave up {gave_up_near} at {}", near.chi2);
}

/// Broyden updates of the descent's Jacobian (least_squares.rs) cost fewer
/// simulations than differencing it at every iteration, and reach the same
/// minimum from most starts: three series of the paper pair (seeds 5-7),
/// five starts each, up to 50 % off in c_S and 20 % in mu_SN. Measured
/// (the midpoint integrator): 830 against 960 simulations; the minimum
/// (within 1 % of the better of the two) from 10 of 15 starts by Broyden, 14
/// by differencing. (With semi-implicit Euler: 911 against 1297. One start,
/// as this test had before, went either way: 44 against 29 simulations from
/// seed 5's first start now, 39 against 68 then.)
#[test]
fn broyden_updates_cost_fewer_simulations_than_differencing_and_reach_the_minimum_from_most_starts() {
    use rollmap::calibrate::least_squares::{levenberg_marquardt, levenberg_marquardt_differenced};
    use rollmap::calibrate::space::{families, unit_of};
    let soil = common::sandbed();
    let base = families().into_iter().find(|f| f.name == "baseline").unwrap();
    let starts = [(1.3, 1.1), (0.7, 0.9), (1.5, 1.0), (1.0, 1.2), (0.8, 1.1)];
    let (mut sims_b, mut sims_d, mut min_b, mut min_d) = (0, 0, 0, 0);
    for seed in [5u64, 6, 7] {
        let tmp = tempfile::tempdir().unwrap();
        let runs = vec![("v24".into(), 24.0 / 3.6, 0.0), ("v20".into(), 20.0 / 3.6, 0.0)];
        write_series(&common::synth_spec("broyden", soil.clone(), runs, seed), tmp.path()).unwrap();
        let s = Series::load(tmp.path()).unwrap();
        let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap();
        for (fc, fm) in starts {
            let u0 = unit_of(&base, &[fc * soil.c_s_npm, soil.d_s_nspm, soil.mu_sn * fm]);
            let (b, d) = (levenberg_marquardt(&p, &base, &u0), levenberg_marquardt_differenced(&p, &base, &u0));
            println!(
                "seed {seed}, start ({fc}, {fm}): Broyden {:.2} ({} simulations), differenced {:.2} ({})",
                b.chi2, b.evaluations, d.chi2, d.evaluations
            );
            let best = b.chi2.min(d.chi2);
            (sims_b, sims_d) = (sims_b + b.evaluations, sims_d + d.evaluations);
            min_b += usize::from(b.chi2 <= 1.01 * best);
            min_d += usize::from(d.chi2 <= 1.01 * best);
        }
    }
    println!("simulations: Broyden {sims_b}, differenced {sims_d}; at the minimum: Broyden {min_b}, differenced {min_d} of 15");
    assert!(sims_b < sims_d, "Broyden {sims_b} vs differenced {sims_d} simulations");
    assert!(2 * min_b > 15, "Broyden reached the minimum from only {min_b} of 15 starts");
}

/// The trigger-offset profile reads every shift from one step trace
/// (objective.rs `trace_steps`): its samples are exactly those of simulating
/// the run with its time stamps shifted, for shifts on and off the step grid,
/// early and late.
#[test]
fn a_step_trace_gives_the_shifted_runs_samples_exactly() {
    use rollmap::calibrate::objective::{simulate, trace_steps};
    use rollmap::physics::params::VehicleParams;
    use rollmap::physics::soil::SoilParams;
    use rollmap::simulation::soil_trip::Integration;
    let tmp = tempfile::tempdir().unwrap();
    let soil = common::sandbed();
    write_series(&common::synth_spec("trace", soil.clone(), vec![("v22".into(), 22.0 / 3.6, 10.0)], 2), tmp.path()).unwrap();
    let s = Series::load(tmp.path()).unwrap();
    let vp = VehicleParams::<f64>::from_file(&common::suv());
    let sp = SoilParams::<f64>::from_file(&soil);
    let integ = Integration::default();
    let run = &s.runs[0];
    let n = 400;
    let trace = trace_steps(&vp, &sp, run, run.t_s[n - 1] + 0.02, &integ);
    // (-0.45 h and 0.55 h put samples just inside and outside half a step.)
    for shift in [-0.0123, -2.5e-4, -1.125e-4, 0.0, 1e-4, 1.375e-4, 5e-4, 0.0191] {
        let mut shifted = run.clone();
        shifted.t_s.iter_mut().for_each(|t| *t -= shift);
        let sim = simulate(&vp, &sp, &shifted, n, false, &integ);
        let read = trace.at(shifted.t_s.iter().take(n).copied()).expect("within the trace");
        for (k, row) in read.iter().enumerate() {
            for (c, channel) in sim.channels.iter().enumerate() {
                assert_eq!(row[c], channel[k], "shift {shift}: sample {k}, channel {c}");
            }
            assert_eq!(row[6], sim.roll_deg[k], "shift {shift}: roll at sample {k}");
        }
    }
    // Past its end the trace says so instead of inventing samples.
    assert!(trace.at(run.t_s.iter().take(n).map(|t| t + 0.05)).is_none());
}

/// A descent from an optimum that a small change moved
/// (least_squares.rs `levenberg_marquardt_near`) ends at a hundredth of
/// the tempering scale s there, not of a plain chi2 unit: on a series made
/// with another tire (s about 7), from four starts 5-15 % off the optimum,
/// it costs fewer simulations in all than the plain descent and ends
/// within a tenth of s of it from each. Measured: 49 against 64
/// simulations, every end within 0.005 of the plain one's chi2.
#[test]
fn a_descent_near_an_optimum_stops_at_a_hundredth_of_the_tempering_scale() {
    use rollmap::calibrate::least_squares::{levenberg_marquardt, levenberg_marquardt_near};
    use rollmap::calibrate::space::{families, unit_of};
    use rollmap::calibrate::tempering::tempering;
    let soil = common::sandbed();
    let v = common::suv_with_another_tire();
    let tmp = tempfile::tempdir().unwrap();
    let runs = vec![("v24".into(), 24.0 / 3.6, 0.0), ("v20".into(), 20.0 / 3.6, 0.0)];
    let spec = rollmap::measured::synth::SynthSpec { vehicle: v, ..common::synth_spec("near", soil.clone(), runs, 7) };
    write_series(&spec, tmp.path()).unwrap();
    let s = Series::load(tmp.path()).unwrap();
    let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap();
    let base = families().into_iter().find(|f| f.name == "baseline").unwrap();
    let opt = levenberg_marquardt(&p, &base, &unit_of(&base, &[soil.c_s_npm, soil.d_s_nspm, soil.mu_sn]));
    let x = base.at_unit(&opt.u);
    let t = tempering(&p, &base, &x);
    assert!(t.scale > 3.0, "the other tire should temper the chi2: s {:.2}", t.scale);
    let (mut sims_plain, mut sims_near) = (0, 0);
    for (fc, fd, fm) in [(1.05, 1.0, 1.0), (1.15, 1.0, 1.1), (0.85, 1.1, 0.95), (1.1, 0.9, 1.05)] {
        let u0 = unit_of(&base, &[fc * x[0], fd * x[1], fm * x[2]]);
        let (plain, near) = (levenberg_marquardt(&p, &base, &u0), levenberg_marquardt_near(&p, &base, &u0));
        println!(
            "s {:.2}, optimum {:.3}; from ({fc}, {fd}, {fm}) x it: plain {:.3} ({} simulations), near {:.3} ({})",
            t.scale, opt.chi2, plain.chi2, plain.evaluations, near.chi2, near.evaluations
        );
        assert!(near.chi2 <= plain.chi2 + 0.1 * t.scale, "near {:.3} vs plain {:.3} (s {:.2})", near.chi2, plain.chi2, t.scale);
        (sims_plain, sims_near) = (sims_plain + plain.evaluations, sims_near + near.evaluations);
    }
    println!("simulations: plain {sims_plain}, near {sims_near}");
    assert!(sims_near < sims_plain, "near {sims_near} vs plain {sims_plain} simulations");
}

/// Where Gauss-Newton crawls along a valley (soil plasticity: loading and
/// unloading make the residuals kinked), the polish walks on from the best
/// descent's end (search.rs `polish_descents`): from a start 30 % off in
/// c_S and 10 % in mu_SN with the effect neutral, the descent ends at its
/// iteration limit still gaining, and the walk and the descent after it
/// end lower.
#[test]
fn the_polish_walks_on_where_the_descent_crawls() {
    use rollmap::calibrate::least_squares::levenberg_marquardt;
    use rollmap::calibrate::search::polish_descents;
    use rollmap::calibrate::space::{families, unit_of};
    let mut soil = common::sandbed();
    soil.effects.apply("soil_plasticity:elastic_share=0.15").unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let runs = [(24.0, 0.0), (20.0, 0.0), (24.0, 30.0), (20.0, 30.0)].iter().map(|&(v, y)| (format!("v{v}-psi{y}"), v / 3.6, y)).collect();
    write_series(&common::synth_spec("plasticity", soil.clone(), runs, 3), tmp.path()).unwrap();
    let s = Series::load(tmp.path()).unwrap();
    let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap();
    let fam = families().into_iter().find(|f| f.name == "soil_plasticity").unwrap();
    let start = unit_of(&fam, &fam.with_soil(&[1.3 * soil.c_s_npm, soil.d_s_nspm, 1.1 * soil.mu_sn], fam.neutral().unwrap()));
    let lm = levenberg_marquardt(&p, &fam, &start);
    let ends = polish_descents(&p, &fam, &[start], 160);
    let best = ends.iter().map(|e| e.1).fold(f64::INFINITY, f64::min);
    let spent: usize = ends.iter().map(|e| e.2).sum();
    println!("descent: chi2 {:.1} ({} simulations, converged {}); polish: {best:.1} ({spent})", lm.chi2, lm.evaluations, lm.converged);
    assert!(!lm.converged, "the descent converged: this start no longer shows a crawl");
    assert!(best < 0.99 * lm.chi2, "the polish ends at {best:.1}, the descent at {:.1}", lm.chi2);
}

/// A descent towards a chi2 it crawls too slowly to reach gives up on its
/// pace (least_squares.rs `levenberg_marquardt_towards`). The series:
/// calibration_effects' model error outside the library (a stiffer tire
/// with less grip, the paper pair, noise seed 8); the start: the unit
/// coordinates at which that test's effect search began its early descent
/// of velocity_shear (the best of its short-window populations; on the
/// search's own stage of the problem, so the chi2 there differs from this
/// problem's); the target: 0.95 of the plain
/// descent's end, 163 320. The Gauss-Newton model does not say "out of
/// reach" there while each step gains a few per cent of the gap. Measured:
/// from 227 313 it gives up after 51 simulations at 178 073; without the
/// pace rule (tried) it ran its 25 iterations, 152 simulations, to 173 837,
/// short of the target all the same (the plain descent: 171 916 after 81).
#[test]
fn a_descent_that_crawls_gives_up_on_a_target_its_pace_cannot_reach() {
    use rollmap::calibrate::least_squares::{levenberg_marquardt, levenberg_marquardt_towards};
    use rollmap::calibrate::space::families;
    let v = common::suv_with_a_stiffer_tire();
    let soil = common::sandbed();
    let tmp = tempfile::tempdir().unwrap();
    let runs = vec![("v24-psi0".into(), 24.0 / 3.6, 0.0), ("v20-psi0".into(), 20.0 / 3.6, 0.0)];
    let spec = rollmap::measured::synth::SynthSpec { vehicle: v, ..common::synth_spec("hidden-effect", soil.clone(), runs, 8) };
    write_series(&spec, tmp.path()).unwrap();
    let s = Series::load(tmp.path()).unwrap();
    let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap();
    let fam = families().into_iter().find(|f| f.name == "velocity_shear").unwrap();
    let start = [0.3882964440908773, 0.6460512124280742, 0.11632167723739929, 0.1754284609972569];
    let lm = levenberg_marquardt(&p, &fam, &start);
    let target = 0.95 * lm.chi2;
    let (m, gave_up) = levenberg_marquardt_towards(&p, &fam, &start, target);
    println!(
        "start {:.1}; target {target:.1}: gave up {gave_up} at {:.1} after {} simulations (plain descent {:.1}, {})",
        p.fit(&fam.candidate(&fam.at_unit(&start))).objective,
        m.chi2,
        m.evaluations,
        lm.chi2,
        lm.evaluations
    );
    assert!(gave_up && m.evaluations < lm.evaluations, "gave up {gave_up} after {} simulations", m.evaluations);
}
