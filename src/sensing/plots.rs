//! The sensing study's pictures: the ROC over each detector's sweep and the
//! time margins of each tuned setting.

use super::evaluate::{DetectorReport, Lead};
use crate::io::output::with_atomic_path;
use crate::io::plot::register_font;
use anyhow::Result;
use plotters::prelude::*;
use std::path::Path;

const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// roc.png: in-time detection rate against misuse-fire rate, one curve per
/// detector over its sweep, the tuned setting ringed.
pub fn roc(path: &Path, title: &str, reports: &[DetectorReport]) -> Result<()> {
    with_atomic_path(path, |tmp| {
        register_font();
        let root = BitMapBackend::new(tmp, (1000, 760)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(title, ("sans-serif", 24))?;
        let mut chart =
            ChartBuilder::on(&root).margin(16).x_label_area_size(50).y_label_area_size(70).build_cartesian_2d(-2.0..102.0, -2.0..102.0)?;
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
            let t = &r.settings[r.tuned];
            let label = format!("{} (tuned: {:.1} % in time, {:.1} % misuse)", r.name, 100.0 * t.detection_rate(), 100.0 * t.misuse_rate());
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))?
                .label(label)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2)));
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled())))?;
            chart.draw_series([Circle::new((100.0 * t.misuse_rate(), 100.0 * t.detection_rate()), 10, c.stroke_width(3))])?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 16))
            .position(SeriesLabelPosition::LowerRight)
            .draw()?;
        root.present()?;
        Ok(())
    })
}

/// margin.png: for each tuned setting, the share of all rollovers detected
/// with at least x ms before the deadline (at x = 0: its in-time detection rate).
pub fn margins(path: &Path, title: &str, reports: &[DetectorReport]) -> Result<()> {
    with_atomic_path(path, |tmp| {
        register_font();
        let root = BitMapBackend::new(tmp, (1000, 640)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(title, ("sans-serif", 24))?;
        let x_max = reports.iter().filter_map(|r| r.settings[r.tuned].margins_s.last().copied()).fold(0.05, f64::max) * 1000.0 * 1.05;
        let mut chart =
            ChartBuilder::on(&root).margin(16).x_label_area_size(50).y_label_area_size(70).build_cartesian_2d(0.0..x_max, 0.0..102.0)?;
        chart
            .configure_mesh()
            .x_desc("time margin: deadline - fire [ms]")
            .y_desc("rollovers detected with at least this margin [%]")
            .label_style(("sans-serif", 16))
            .axis_desc_style(("sans-serif", 18))
            .draw()?;
        for (k, r) in reports.iter().enumerate() {
            let c = COLOURS[k % COLOURS.len()];
            let s = &r.settings[r.tuned];
            let n = s.rollovers.max(1) as f64;
            let m = &s.margins_s;
            let mut pts = vec![(0.0, 100.0 * m.len() as f64 / n)];
            for (i, x) in m.iter().enumerate() {
                let above = (m.len() - i) as f64;
                pts.push((x * 1000.0, 100.0 * above / n));
                pts.push((x * 1000.0, 100.0 * (above - 1.0) / n));
            }
            let med = s.margin_quantile_s(0.5).map(|v| format!("{:.0}", v * 1000.0)).unwrap_or("-".into());
            let label = format!("{} (median {med} ms)", r.name);
            chart
                .draw_series(LineSeries::new(pts, c.stroke_width(2)))?
                .label(label)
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

/// lead.png: for each pre-crash detector, the distribution of its lead over
/// the phase plane on the rollovers both detect in time (share of those
/// rollovers with at least x ms lead).
pub fn leads(path: &Path, title: &str, leads: &[Lead], colour_of: &dyn Fn(&str) -> usize) -> Result<()> {
    with_atomic_path(path, |tmp| {
        register_font();
        let root = BitMapBackend::new(tmp, (1000, 640)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(title, ("sans-serif", 24))?;
        let x_max = leads.iter().filter_map(|l| l.leads_s.last().copied()).fold(0.05, f64::max) * 1000.0 * 1.05;
        let mut chart =
            ChartBuilder::on(&root).margin(16).x_label_area_size(50).y_label_area_size(70).build_cartesian_2d(0.0..x_max, 0.0..102.0)?;
        chart
            .configure_mesh()
            .x_desc("lead over the phase plane: t_phase_plane - t_fire [ms]")
            .y_desc("rollovers both detect with at least this lead [%]")
            .label_style(("sans-serif", 16))
            .axis_desc_style(("sans-serif", 18))
            .draw()?;
        for l in leads {
            let c = COLOURS[colour_of(&l.early) % COLOURS.len()];
            let n = l.leads_s.len().max(1) as f64;
            let mut pts = vec![];
            for (i, x) in l.leads_s.iter().enumerate() {
                let above = (l.leads_s.len() - i) as f64;
                pts.push((x * 1000.0, 100.0 * above / n));
                pts.push((x * 1000.0, 100.0 * (above - 1.0) / n));
            }
            let med = super::evaluate::quantile(&l.leads_s, 0.5).map(|v| format!("{:.0}", v * 1000.0)).unwrap_or("-".into());
            chart
                .draw_series(LineSeries::new(pts, c.stroke_width(2)))?
                .label(format!("{} over {} ({} rollovers, median {med} ms)", l.early, l.late, l.both))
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
