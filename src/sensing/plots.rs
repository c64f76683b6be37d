//! The sensing study's pictures: the ROC over each detector's sweep and the
//! time margins of each tuned setting.

use super::evaluate::{DetectorReport, Lead};
use crate::io::output::with_atomic_path;
use crate::io::plot::{register_font, COLOURS};
use anyhow::Result;
use plotters::prelude::*;
use std::path::Path;

/// roc.png: in-time detection rate against misuse-fire rate, one curve per
/// detector over its sweep, the tuned setting ringed.
pub fn roc(path: &Path, title: &str, reports: &[DetectorReport]) -> Result<()> {
    with_atomic_path(path, |tmp| {
        register_font();
        let root = BitMapBackend::new(tmp, (1500, 760)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(title, ("sans-serif", 24))?;
        // Left: the whole sweep; right: the corner where tuned settings sit
        // (misuse 0-2 %, detection 50-100 %).
        let (left, right) = root.split_horizontally(800);
        for (area, (x, y), legend) in [(&left, ((-2.0, 102.0), (-2.0, 102.0)), true), (&right, ((-0.05, 2.0), (50.0, 100.5)), false)] {
            let mut chart = ChartBuilder::on(area)
                .margin(16)
                .caption(if legend { "every setting" } else { "zoom: misuse below 2 %" }, ("sans-serif", 18))
                .x_label_area_size(50)
                .y_label_area_size(70)
                .build_cartesian_2d(x.0..x.1, y.0..y.1)?;
            chart
                .configure_mesh()
                .x_desc("misuse runs fired on [%]")
                .y_desc("rollovers detected in time [%]")
                .label_style(("sans-serif", 16))
                .axis_desc_style(("sans-serif", 18))
                .draw()?;
            for (k, r) in reports.iter().enumerate() {
                let c = COLOURS[k % COLOURS.len()];
                let mut pts: Vec<(f64, f64)> = r.settings.iter().map(|s| (100.0 * s.misuse_rate(), 100.0 * s.detection_rate())).collect();
                pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
                let inside: Vec<(f64, f64)> = pts.iter().copied().filter(|p| p.0 <= x.1 && p.1 >= y.0).collect();
                let t = &r.settings[r.tuned];
                let label =
                    format!("{} (tuned: {:.1} % in time, {:.2} % misuse)", r.name, 100.0 * t.detection_rate(), 100.0 * t.misuse_rate());
                let line = chart.draw_series(LineSeries::new(if legend { pts.clone() } else { inside.clone() }, c.stroke_width(2)))?;
                if legend {
                    line.label(label).legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2)));
                }
                chart.draw_series(inside.iter().map(|&p| Circle::new(p, 4, c.filled())))?;
                let tp = (100.0 * t.misuse_rate(), 100.0 * t.detection_rate());
                if tp.0 <= x.1 && tp.1 >= y.0 {
                    chart.draw_series([Circle::new(tp, 10, c.stroke_width(3))])?;
                }
            }
            if legend {
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .label_font(("sans-serif", 16))
                    .position(SeriesLabelPosition::LowerRight)
                    .draw()?;
            }
        }
        root.present()?;
        Ok(())
    })
}

/// One curve of a survival chart: its label, colour index, the values
/// (ascending, [s]) and the count the shares are of.
struct Curve {
    label: String,
    colour: usize,
    values_s: Vec<f64>,
    of: usize,
}

/// A step chart of "share of `of` with at least x ms" per curve (margins, leads).
fn survival_chart(path: &Path, title: &str, x_desc: &str, y_desc: &str, curves: &[Curve]) -> Result<()> {
    with_atomic_path(path, |tmp| {
        register_font();
        let root = BitMapBackend::new(tmp, (1000, 640)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(title, ("sans-serif", 24))?;
        let x_max = curves.iter().filter_map(|c| c.values_s.last().copied()).fold(0.05, f64::max) * 1000.0 * 1.05;
        let mut chart =
            ChartBuilder::on(&root).margin(16).x_label_area_size(50).y_label_area_size(70).build_cartesian_2d(0.0..x_max, 0.0..102.0)?;
        chart.configure_mesh().x_desc(x_desc).y_desc(y_desc).label_style(("sans-serif", 16)).axis_desc_style(("sans-serif", 18)).draw()?;
        for cv in curves {
            let c = COLOURS[cv.colour % COLOURS.len()];
            let (m, n) = (&cv.values_s, cv.of.max(1) as f64);
            let mut pts = vec![(0.0, 100.0 * m.len() as f64 / n)];
            for (i, x) in m.iter().enumerate() {
                let above = (m.len() - i) as f64;
                pts.push((x * 1000.0, 100.0 * above / n));
                pts.push((x * 1000.0, 100.0 * (above - 1.0) / n));
            }
            chart
                .draw_series(LineSeries::new(pts, c.stroke_width(2)))?
                .label(cv.label.as_str())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
        root.present()?;
        Ok(())
    })
}

fn ms_median(v: &[f64]) -> String {
    super::evaluate::quantile(v, 0.5).map(|x| format!("{:.0}", x * 1000.0)).unwrap_or("-".into())
}

/// margin.png: for each tuned setting, the share of all rollovers detected
/// with at least x ms before the deadline (at x = 0: its in-time detection rate).
pub fn margins(path: &Path, title: &str, reports: &[DetectorReport]) -> Result<()> {
    let curves: Vec<Curve> = reports
        .iter()
        .enumerate()
        .map(|(k, r)| {
            let s = &r.settings[r.tuned];
            Curve {
                label: format!("{} (median {} ms)", r.name, ms_median(&s.margins_s)),
                colour: k,
                values_s: s.margins_s.clone(),
                of: s.rollovers,
            }
        })
        .collect();
    survival_chart(path, title, "time margin: deadline - fire [ms]", "rollovers detected with at least this margin [%]", &curves)
}

/// lead.png: for each pre-crash detector, the distribution of its lead over
/// the phase plane on the rollovers both detect in time (share of those
/// rollovers with at least x ms lead).
pub fn leads(path: &Path, title: &str, leads: &[Lead], colour_of: &dyn Fn(&str) -> usize) -> Result<()> {
    let curves: Vec<Curve> = leads
        .iter()
        .map(|l| Curve {
            label: format!("{} over {} ({} rollovers, median {} ms)", l.early, l.late, l.both, ms_median(&l.leads_s)),
            colour: colour_of(&l.early),
            values_s: l.leads_s.clone(),
            of: l.leads_s.len(),
        })
        .collect();
    survival_chart(
        path,
        title,
        "lead over the phase plane: t_phase_plane - t_fire [ms]",
        "rollovers both detect with at least this lead [%]",
        &curves,
    )
}
