//! The paper's timing as a calibration target (ignored: about two minutes
//! on 2 cores with the software adapter; docs/physics-checks.md "The
//! paper's timing"). Searches the soil, and one effect setting of the
//! library at a time (studies/targets/paper-timing.toml), for the full
//! model to roll over at 24 km/h reaching 90 deg at the paper's 0.55 s and
//! not at 20 km/h with its largest roll at 0.7 s; prints the best fit of
//! each setting, runs the overall best on the CPU reference with traces and
//! draws both runs against the paper's times into
//! target/paper-timing/paper-timing.png.
//!
//! `cargo test --release --test paper_timing -- --ignored --nocapture`

mod common;
use rollmap::analysis::paper_timing::{search, TimingTarget};
use rollmap::engine::Backend;
use rollmap::io::plot::{stacked_panels, Panel, Series};
use rollmap::simulation::soil_trip::{run_soil_trip, Integration, ModelKind};
use std::path::Path;

#[test]
#[ignore]
fn the_soil_that_gives_the_papers_timing() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("studies/targets/paper-timing.toml");
    let (t, vehicle) = TimingTarget::load(&file).unwrap();
    let backend = common::gpu().unwrap_or(Backend::Cpu { f64: true });
    let base = common::sandbed();
    let fits = search(&t, &vehicle, &base, &backend).unwrap();
    let feasible = fits.iter().filter(|f| f.outcomes_right).count();
    println!("{} soils tried, {feasible} with both outcomes right", fits.len());
    println!("| effect | c_S [N/m] | d_S [N s/m] | mu_SN | 24 km/h: 90 deg at [s] | 20 km/h: peak [deg] at [s] | cost |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for e in &t.search.effects {
        if let Some(f) = fits.iter().find(|f| &f.effect == e) {
            println!(
                "| {e} | {:.0} | {:.0} | {:.4} | {:?} | {:.1} at {:.3} | {:.2} |",
                f.c_s_npm, f.d_s_nspm, f.mu_sn, f.rollover.t_rollover_s, f.no_rollover.phi_max_deg, f.no_rollover.t_phi_max_s, f.cost
            );
        }
    }
    let best = &fits[0];
    assert!(best.cost.is_finite(), "no soil in the space gives both outcomes");
    // The best on the CPU reference in f64, with traces.
    let soil = best.soil(&base).unwrap();
    let (vp, sp) = (common::params::<f64>(&vehicle), common::soil::<f64>(&soil));
    let integ = Integration::default();
    let yaw = t.yaw_deg.to_radians();
    let (a, ra) = run_soil_trip(ModelKind::Full, &vp, &sp, t.rollover.sled_speed_mps, yaw, &integ, true);
    let (b, rb) = run_soil_trip(ModelKind::Full, &vp, &sp, t.no_rollover.sled_speed_mps, yaw, &integ, true);
    let final_roll = rb.last().map(|r| r.roll_deg).unwrap_or(0.0);
    println!(
        "best ({}, c_S {:.0}, d_S {:.0}, mu_SN {:.4}) on the CPU reference: 24 km/h rolls over {} at {:?} s (paper 0.55); 20 km/h peak {:.1} deg at {:.3} s (paper 0.70), ends at {final_roll:.1} deg ({:?} at {:.2} s)",
        best.effect, best.c_s_npm, best.d_s_nspm, best.mu_sn, a.rolled_over, a.t_rollover_s, b.phi_max_deg, b.t_phi_max_s, b.end, b.t_end_s
    );
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/paper-timing");
    std::fs::create_dir_all(&out).unwrap();
    let trace = |rows: &[rollmap::simulation::soil_trip::TraceRow]| rows.iter().map(|r| (r.t_s, r.roll_deg)).collect::<Vec<_>>();
    let vline = |x: f64, lo: f64, hi: f64, name: &str| Series { name: name.into(), points: vec![(x, lo), (x, hi)] };
    let label = format!("{}; c_S = {:.0} N/m, d_S = {:.0} N s/m, mu_SN = {:.4}", best.effect, best.c_s_npm, best.d_s_nspm, best.mu_sn);
    let panels = [
        Panel {
            y_label: "roll angle [deg], 24 km/h".into(),
            series: vec![
                Series { name: label.clone(), points: trace(&ra) },
                vline(t.rollover.t_roll_s, 0.0, 90.0, "paper: 90 deg at 0.55 s"),
            ],
            marks: vec![(90.0, String::new())],
            x_label: None,
        },
        Panel {
            y_label: "roll angle [deg], 20 km/h".into(),
            series: vec![
                Series { name: label.clone(), points: trace(&rb) },
                vline(t.no_rollover.t_peak_s, -10.0, 60.0, "paper: largest roll at 0.7 s"),
            ],
            marks: vec![(0.0, String::new())],
            x_label: None,
        },
    ];
    let title = "The paper's timing: the best soil found (full model, yaw 0)";
    stacked_panels(&out.join("paper-timing.png"), title, "time [s]", &panels).unwrap();
    println!("wrote {}", out.join("paper-timing.png").display());
}
