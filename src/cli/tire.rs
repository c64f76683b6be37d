//! `rollmap tire`: the tire characteristics of a vehicle's tire data.

use anyhow::{bail, Context, Result};
use clap::Args;
use rollmap::analysis::tire_curves::{sweep, TireRow, COMBINED_FIXED_SLIPS};
use rollmap::io::plot::{stacked_panels, Panel, Series};
use rollmap::io::VehicleFile;
use rollmap::physics::params::VehicleParams;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct TireArgs {
    /// Vehicle: a name known to rollmap (`scaled-suv`) or a vehicle file.
    #[arg(long, default_value = "scaled-suv")]
    pub vehicle: String,
    /// Wheel loads [N], comma separated.
    #[arg(long, value_delimiter = ',', default_value = "40,80")]
    pub load_n: Vec<f64>,
    /// Write tire.csv and tire.png here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the CSV (columns curve, fz_n, sx, sy, fx_n, fy_n) to standard output.
    #[arg(long)]
    pub csv: bool,
    /// Slip steps from -1 to 1.
    #[arg(long, default_value_t = 200)]
    pub steps: usize,
}

pub fn tire(a: TireArgs) -> Result<()> {
    let v = VehicleFile::load(&a.vehicle)?;
    for note in v.tire_consistency_notes() {
        eprintln!("note: {note}");
    }
    for &f in &a.load_n {
        if !(f.is_finite() && f > 0.0 && f <= 3.0 * v.tire.fz_nom_n) {
            bail!("--load-n: {f} N must lie in (0, 3 F_zN = {} N] (T2 clamps the load ratio at 3)", 3.0 * v.tire.fz_nom_n);
        }
    }
    if a.steps < 2 || a.steps > 100_000 {
        bail!("--steps: must lie in [2, 100000]");
    }
    let p = VehicleParams::<f64>::from_file(&v);
    let rows = sweep(&p.tire, &a.load_n, a.steps);
    if a.csv {
        let mut w = csv::Writer::from_writer(std::io::stdout());
        for r in &rows {
            w.serialize(r)?;
        }
        w.flush()?;
    }
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        rollmap::io::output::write_csv(&dir.join("tire.csv"), &rows)?;
        let png = dir.join("tire.png");
        rollmap::io::output::with_atomic_path(&png, |path| plot(path, &v.name, &a.load_n, &rows))?;
        if !a.csv {
            println!("wrote {} and {}", dir.join("tire.csv").display(), png.display());
        }
    }
    if !a.csv {
        let t = &v.tire;
        println!("tire of {}: r_0 = {} m, F_zN = {} N", v.name, t.unloaded_radius_m, t.fz_nom_n);
        for &fz in &a.load_n {
            let q = fz / p.tire.fz_nom;
            let cx = rollmap::physics::tmeasy::curve_at_load(&p.tire.x, q);
            let cy = rollmap::physics::tmeasy::curve_at_load(&p.tire.y, q);
            println!(
                "  F_z = {fz:6.1} N  x: dF0 {:7.1} N, F_M {:5.1} N at s_M {:.3}, F_S {:5.1} N from s_S {:.3}  (mu_M {:.3})",
                cx.df0,
                cx.fm,
                cx.sm,
                cx.fs,
                cx.ss,
                cx.fm / fz
            );
            println!(
                "  {:14}y: dF0 {:7.1} N, F_M {:5.1} N at s_M {:.3}, F_S {:5.1} N from s_S {:.3}  (mu_M {:.3})",
                "",
                cy.df0,
                cy.fm,
                cy.sm,
                cy.fs,
                cy.ss,
                cy.fm / fz
            );
        }
    }
    Ok(())
}

fn plot(path: &std::path::Path, name: &str, loads: &[f64], rows: &[TireRow]) -> Result<()> {
    let series = |curve: &str, x: fn(&TireRow) -> f64, y: fn(&TireRow) -> f64, label: &dyn Fn(f64) -> String| {
        loads
            .iter()
            .map(|&fz| Series {
                name: label(fz),
                points: rows.iter().filter(|r| r.curve == curve && r.fz_n == fz).map(|r| (x(r), y(r))).collect(),
            })
            .collect::<Vec<_>>()
    };
    let mut cx = vec![];
    let mut cy = vec![];
    for fixed in [COMBINED_FIXED_SLIPS[0], COMBINED_FIXED_SLIPS[2]] {
        for s in series(&format!("combined_x_at_sy={fixed}"), |r| r.sx, |r| r.fx_n, &|fz| format!("F_z {fz} N, s_y = {fixed}")) {
            cx.push(s);
        }
        for s in series(&format!("combined_y_at_sx={fixed}"), |r| r.sy, |r| r.fy_n, &|fz| format!("F_z {fz} N, s_x = {fixed}")) {
            cy.push(s);
        }
    }
    let panels = [
        Panel {
            y_label: "F_x [N]".into(),
            series: series("pure_x", |r| r.sx, |r| r.fx_n, &|fz| format!("pure, F_z {fz} N")),
            marks: vec![(0.0, String::new())],
            x_label: Some("longitudinal slip s_x [-]".into()),
        },
        Panel {
            y_label: "F_y [N]".into(),
            series: series("pure_y", |r| r.sy, |r| r.fy_n, &|fz| format!("pure, F_z {fz} N")),
            marks: vec![(0.0, String::new())],
            x_label: Some("lateral slip s_y [-]".into()),
        },
        Panel {
            y_label: "F_x [N] (combined)".into(),
            series: cx,
            marks: vec![(0.0, String::new())],
            x_label: Some("longitudinal slip s_x [-]".into()),
        },
        Panel {
            y_label: "F_y [N] (combined)".into(),
            series: cy,
            marks: vec![(0.0, String::new())],
            x_label: Some("lateral slip s_y [-]".into()),
        },
    ];
    stacked_panels(path, &format!("TMeasy characteristics of {name}"), "slip [-]", &panels)
}
