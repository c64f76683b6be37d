//! Heatmap pictures of a threshold map: v_crit over two axes (or the
//! difference of two models), labelled axes with units, a colour bar, and the
//! special cells (none in range, rolls at min, non-monotone, diverged) marked.

use super::search::Status;
use anyhow::Result;
use plotters::prelude::*;
use plotters::style::colors::colormaps::{ColorMap, ViridisRGB};
use std::path::Path;

/// One cell of a heatmap.
#[derive(Clone, Debug)]
pub enum MapCell {
    Value(f64),
    /// A cell without a number, with its short label (e.g. `none`, `<min`, `n-m`, `div`, `S:none`).
    Marked {
        label: String,
        kind: Status,
    },
    Missing,
}

pub struct Heatmap<'a> {
    pub title: String,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub x_values: Vec<String>,
    pub y_values: Vec<String>,
    /// cells[iy][ix]
    pub cells: Vec<Vec<MapCell>>,
    pub bar_label: String,
    /// Colour range; a diverging map is symmetric about 0.
    pub range: (f64, f64),
    pub diverging: bool,
    pub legend: Vec<String>,
    /// Points drawn over the cells, at fractional cell coordinates (0.5 is a
    /// cell's centre): (x, y, filled, label), e.g. the measured runs.
    pub points: Vec<(f64, f64, bool, String)>,
}

fn diverging_colour(f: f64) -> RGBColor {
    // Blue (0) - white (0.5) - red (1).
    let f = f.clamp(0.0, 1.0);
    let (b, w, r) = ((33.0, 102.0, 172.0), (247.0, 247.0, 247.0), (178.0, 24.0, 43.0));
    let mix = |a: f64, b: f64, t: f64| (a + (b - a) * t) as u8;
    if f < 0.5 {
        let t = f / 0.5;
        RGBColor(mix(b.0, w.0, t), mix(b.1, w.1, t), mix(b.2, w.2, t))
    } else {
        let t = (f - 0.5) / 0.5;
        RGBColor(mix(w.0, r.0, t), mix(w.1, r.1, t), mix(w.2, r.2, t))
    }
}

impl Heatmap<'_> {
    fn colour(&self, v: f64) -> RGBColor {
        let (lo, hi) = self.range;
        let f = if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
        if self.diverging {
            diverging_colour(f)
        } else {
            ViridisRGB.get_color(f.clamp(0.0, 1.0))
        }
    }

    pub fn draw(&self, path: &Path) -> Result<()> {
        crate::io::plot::register_font();
        let nx = self.x_values.len();
        let ny = self.y_values.len();
        let root = BitMapBackend::new(path, (1150, 780)).into_drawing_area();
        root.fill(&WHITE)?;
        let (main, side) = root.split_horizontally(900);
        let mut chart = ChartBuilder::on(&main)
            .caption(&self.title, ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(70)
            .y_label_area_size(100)
            .build_cartesian_2d(0f64..nx as f64, 0f64..ny as f64)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(0)
            .y_labels(0)
            .x_desc(self.x_label)
            .y_desc(self.y_label)
            .axis_desc_style(("sans-serif", 18))
            .draw()?;
        let small = nx <= 24 && ny <= 24;
        for (iy, row) in self.cells.iter().enumerate() {
            for (ix, c) in row.iter().enumerate() {
                let (x0, y0, x1, y1) = (ix as f64, iy as f64, ix as f64 + 1.0, iy as f64 + 1.0);
                let (fill, text) = match c {
                    MapCell::Value(v) => (self.colour(*v), if small { format!("{v:.2}") } else { String::new() }),
                    MapCell::Marked { label, kind } => (
                        match kind {
                            Status::NoneInRange => RGBColor(215, 215, 215),
                            Status::RollsAtMin => RGBColor(60, 60, 60),
                            Status::NonMonotone => RGBColor(230, 130, 230),
                            Status::Undecided => RGBColor(214, 110, 40),
                            Status::Diverged => RGBColor(230, 30, 30),
                            Status::Threshold => RGBColor(170, 170, 120),
                        },
                        label.clone(),
                    ),
                    MapCell::Missing => (WHITE, String::new()),
                };
                chart.draw_series(std::iter::once(Rectangle::new([(x0, y0), (x1, y1)], fill.filled())))?;
                chart.draw_series(std::iter::once(Rectangle::new([(x0, y0), (x1, y1)], WHITE.stroke_width(1))))?;
                if !text.is_empty() {
                    let lum = 0.299 * fill.0 as f64 + 0.587 * fill.1 as f64 + 0.114 * fill.2 as f64;
                    let tc = if lum < 110.0 { WHITE } else { BLACK };
                    let size = if nx > 12 { 11 } else { 14 };
                    let style = TextStyle::from(("sans-serif", size).into_font()).color(&tc).pos(plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    ));
                    let p = chart.backend_coord(&(x0 + 0.5, y0 + 0.5));
                    root.draw(&Text::new(text, p, style))?;
                }
            }
        }
        for (x, y, filled, label) in &self.points {
            let style = if *filled { BLACK.filled() } else { BLACK.stroke_width(2) };
            chart.draw_series(std::iter::once(Circle::new((*x, *y), 7, style)))?;
            let p = chart.backend_coord(&(*x, *y));
            root.draw(&Text::new(label.clone(), (p.0 + 10, p.1 - 18), ("sans-serif", 13).into_font()))?;
        }
        // Tick labels at the cell centres, the axis values themselves.
        let tick = |h, v| TextStyle::from(("sans-serif", 14).into_font()).pos(plotters::style::text_anchor::Pos::new(h, v));
        use plotters::style::text_anchor::{HPos, VPos};
        let stride_x = nx.div_ceil(16).max(1);
        for (ix, label) in self.x_values.iter().enumerate().filter(|(i, _)| i % stride_x == 0) {
            let p = chart.backend_coord(&(ix as f64 + 0.5, 0.0));
            root.draw(&Text::new(label.clone(), (p.0, p.1 + 8), tick(HPos::Center, VPos::Top)))?;
        }
        let stride_y = ny.div_ceil(20).max(1);
        for (iy, label) in self.y_values.iter().enumerate().filter(|(i, _)| i % stride_y == 0) {
            let p = chart.backend_coord(&(0.0, iy as f64 + 0.5));
            root.draw(&Text::new(label.clone(), (p.0 - 8, p.1), tick(HPos::Right, VPos::Center)))?;
        }
        // Colour bar.
        let (bar_area, legend_area) = side.split_vertically(520);
        let (lo, hi) = if self.range.1 > self.range.0 { self.range } else { (self.range.0 - 0.5, self.range.0 + 0.5) };
        let mut bar = ChartBuilder::on(&bar_area)
            .margin_top(60)
            .margin_bottom(20)
            .margin_right(120)
            .y_label_area_size(0)
            .right_y_label_area_size(60)
            .build_cartesian_2d(0f64..1f64, lo..hi)?;
        bar.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc(self.bar_label.as_str())
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        let n = 100;
        for k in 0..n {
            let a = lo + (hi - lo) * k as f64 / n as f64;
            let b = lo + (hi - lo) * (k + 1) as f64 / n as f64;
            bar.draw_series(std::iter::once(Rectangle::new([(0.0, a), (1.0, b)], self.colour(0.5 * (a + b)).filled())))?;
        }
        for (k, line) in self.legend.iter().enumerate() {
            legend_area.draw(&Text::new(line.clone(), (10, 10 + 22 * k as i32), ("sans-serif", 14).into_font()))?;
        }
        root.present()?;
        Ok(())
    }
}
