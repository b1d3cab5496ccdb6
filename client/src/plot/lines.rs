//! Line plots (scenario runs, `handeyectl log plot`): one axes box, a linear time axis, a linear
//! or log10 value axis, solid or dashed series and a legend; drawn with the shared primitives of
//! [`super`].

use super::{esc, fmt_tick, nice_step, ticks, Axes, Svg};

/// One line.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// CSS colour.
    pub color: &'static str,
    /// Dashed line.
    pub dashed: bool,
    /// (x, y) points; non-finite (and, on a log axis, non-positive) y values break the line.
    pub points: Vec<(f64, f64)>,
}

/// A plot.
#[derive(Debug, Clone)]
pub struct Plot {
    /// Title above the axes.
    pub title: String,
    /// x axis label.
    pub x_label: String,
    /// y axis label.
    pub y_label: String,
    /// log10 y axis.
    pub log_y: bool,
    /// Lowest y shown on a log axis (values below are clipped to it).
    pub log_floor: f64,
    /// Lines.
    pub series: Vec<Series>,
    /// Vertical markers (x, label).
    pub markers: Vec<(f64, String)>,
}

/// Colours for up to eight series.
pub const PALETTE: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf",
];

const W: f64 = 940.0;
const H: f64 = 480.0;
const L: f64 = 80.0;
const R: f64 = 240.0;
const T: f64 = 40.0;
const B: f64 = 50.0;

impl Plot {
    /// Renders the SVG document. Series longer than 2000 points are thinned by stride.
    pub fn render(&self) -> String {
        let ty = |y: f64| -> f64 {
            if self.log_y {
                y.max(self.log_floor).log10()
            } else {
                y
            }
        };
        let ok = |y: f64| y.is_finite() && (!self.log_y || y > 0.0);
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for s in &self.series {
            for &(x, y) in &s.points {
                if x.is_finite() && ok(y) {
                    x0 = x0.min(x);
                    x1 = x1.max(x);
                    y0 = y0.min(ty(y));
                    y1 = y1.max(ty(y));
                }
            }
        }
        if x0 > x1 {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        if x1 - x0 < 1e-12 {
            x1 = x0 + 1.0;
        }
        if self.log_y {
            y0 = y0.floor();
            y1 = y1.ceil().max(y0 + 1.0);
        } else {
            let pad = ((y1 - y0) * 0.05).max(1e-9);
            y0 -= pad;
            y1 += pad;
        }
        let a = Axes {
            left: L,
            top: T,
            width: W - L - R,
            height: H - T - B,
            x: (x0, x1),
            y: (y0, y1),
        };
        let mut o = Svg::new(W, H, 12);
        o.text(
            L + a.width / 2.0,
            22.0,
            "middle",
            r#" font-size="15""#,
            &self.title,
        );
        // Grid and ticks.
        let xs = nice_step(x1 - x0, 8.0);
        for x in ticks(x0, x1, xs) {
            o.vgrid(&a, a.px(x), &fmt_tick(x, xs), H - B + 16.0);
        }
        if self.log_y {
            let mut d = y0;
            while d <= y1 + 1e-9 {
                o.hgrid(&a, a.py(d), &format!("1e{}", d as i64));
                d += if y1 - y0 > 12.0 { 2.0 } else { 1.0 };
            }
        } else {
            let ys = nice_step(y1 - y0, 6.0);
            for y in ticks(y0, y1, ys) {
                o.hgrid(&a, a.py(y), &fmt_tick(y, ys));
            }
        }
        o.frame(&a, "#333");
        o.axis_labels(&a, &self.x_label, H - 10.0, &self.y_label, 18.0);
        for (mx, label) in &self.markers {
            if *mx >= x0 && *mx <= x1 {
                let xp = a.px(*mx);
                o.raw(&format!(
                    "<line x1=\"{xp:.1}\" y1=\"{T}\" x2=\"{xp:.1}\" y2=\"{}\" stroke=\"#888\" stroke-dasharray=\"2,3\"/><text x=\"{:.1}\" y=\"{}\" fill=\"#555\">{}</text>",
                    H - B,
                    xp + 3.0,
                    T + 12.0,
                    esc(label)
                ));
            }
        }
        // Lines.
        for (k, s) in self.series.iter().enumerate() {
            let stride = s.points.len().div_ceil(2000).max(1);
            let n = s.points.len();
            let pts = s
                .points
                .iter()
                .enumerate()
                .filter(|&(i, _)| i % stride == 0 || i + 1 == n)
                .map(|(_, &(x, y))| (x.is_finite() && ok(y)).then(|| (a.px(x), a.py(ty(y)))));
            let dash = if s.dashed {
                r#" stroke-dasharray="6,4""#
            } else {
                ""
            };
            o.path(
                pts,
                &format!(r#"stroke="{}" stroke-width="1.4"{dash}"#, s.color),
            );
            let ly = T + 10.0 + 18.0 * k as f64;
            o.raw(&format!(
                r#"<line x1="{}" y1="{ly}" x2="{}" y2="{ly}" stroke="{}" stroke-width="2"{dash}/><text x="{}" y="{}">{}</text>"#,
                W - R + 12.0,
                W - R + 40.0,
                s.color,
                W - R + 46.0,
                ly + 4.0,
                esc(&s.label)
            ));
        }
        o.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_a_log_plot_with_gaps() {
        let p = Plot {
            title: "e <err>".into(),
            x_label: "t [s]".into(),
            y_label: "error".into(),
            log_y: true,
            log_floor: 1e-16,
            series: vec![Series {
                label: "net".into(),
                color: PALETTE[0],
                dashed: false,
                points: vec![(0.0, 1e-2), (1.0, 1e-5), (2.0, f64::NAN), (3.0, 1e-9)],
            }],
            markers: vec![(1.5, "target".into())],
        };
        let s = p.render();
        assert!(s.starts_with("<svg") && s.ends_with("</svg>\n"));
        assert!(s.contains("e &lt;err&gt;"));
        assert_eq!(
            s.matches(" M").count() + s.matches("\"M").count(),
            2,
            "gap restarts"
        );
        assert!(s.contains(">1e-9<") && s.contains(">1e-2<"));
    }
}
