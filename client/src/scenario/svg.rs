//! Hand-written SVG line plots (no plotting dependency): one axes box, a linear time axis, a
//! linear or log10 value axis, solid or dashed series and a legend.

use std::fmt::Write;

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

fn nice_step(span: f64, target: f64) -> f64 {
    let raw = span / target;
    let mag = 10f64.powf(raw.log10().floor());
    let n = raw / mag;
    let k = if n < 1.5 {
        1.0
    } else if n < 3.0 {
        2.0
    } else if n < 7.0 {
        5.0
    } else {
        10.0
    };
    k * mag
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn fmt_tick(v: f64, step: f64) -> String {
    if step >= 1.0 {
        format!("{v:.0}")
    } else {
        let d = (-step.log10().floor()) as usize;
        format!("{v:.d$}")
    }
}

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
        let px = |x: f64| L + (x - x0) / (x1 - x0) * (W - L - R);
        let py = |y: f64| T + (1.0 - (y - y0) / (y1 - y0)) * (H - T - B);
        let mut o = String::new();
        let _ = writeln!(
            o,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="12">"#
        );
        let _ = writeln!(o, r#"<rect width="{W}" height="{H}" fill="white"/>"#);
        let _ = writeln!(
            o,
            r#"<text x="{}" y="22" font-size="15" text-anchor="middle">{}</text>"#,
            (L + W - R) / 2.0,
            esc(&self.title)
        );
        // Grid and ticks.
        let xs = nice_step(x1 - x0, 8.0);
        let mut x = (x0 / xs).ceil() * xs;
        while x <= x1 + 1e-9 {
            let xp = px(x);
            let _ = writeln!(
                o,
                "<line x1=\"{xp:.1}\" y1=\"{T}\" x2=\"{xp:.1}\" y2=\"{}\" stroke=\"#ddd\"/><text x=\"{xp:.1}\" y=\"{}\" text-anchor=\"middle\">{}</text>",
                H - B,
                H - B + 16.0,
                fmt_tick(x, xs)
            );
            x += xs;
        }
        if self.log_y {
            let mut d = y0;
            while d <= y1 + 1e-9 {
                let yp = py(d);
                let _ = writeln!(
                    o,
                    "<line x1=\"{L}\" y1=\"{yp:.1}\" x2=\"{}\" y2=\"{yp:.1}\" stroke=\"#ddd\"/><text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">1e{}</text>",
                    W - R,
                    L - 6.0,
                    yp + 4.0,
                    d as i64
                );
                d += if y1 - y0 > 12.0 { 2.0 } else { 1.0 };
            }
        } else {
            let ys = nice_step(y1 - y0, 6.0);
            let mut y = (y0 / ys).ceil() * ys;
            while y <= y1 + 1e-12 {
                let yp = py(y);
                let _ = writeln!(
                    o,
                    "<line x1=\"{L}\" y1=\"{yp:.1}\" x2=\"{}\" y2=\"{yp:.1}\" stroke=\"#ddd\"/><text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>",
                    W - R,
                    L - 6.0,
                    yp + 4.0,
                    fmt_tick(y, ys)
                );
                y += ys;
            }
        }
        let _ = writeln!(
            o,
            "<rect x=\"{L}\" y=\"{T}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#333\"/>",
            W - L - R,
            H - T - B
        );
        let _ = writeln!(
            o,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            (L + W - R) / 2.0,
            H - 10.0,
            esc(&self.x_label)
        );
        let _ = writeln!(
            o,
            r#"<text x="18" y="{}" text-anchor="middle" transform="rotate(-90 18 {})">{}</text>"#,
            (T + H - B) / 2.0,
            (T + H - B) / 2.0,
            esc(&self.y_label)
        );
        for (mx, label) in &self.markers {
            if *mx >= x0 && *mx <= x1 {
                let xp = px(*mx);
                let _ = writeln!(
                    o,
                    "<line x1=\"{xp:.1}\" y1=\"{T}\" x2=\"{xp:.1}\" y2=\"{}\" stroke=\"#888\" stroke-dasharray=\"2,3\"/><text x=\"{:.1}\" y=\"{}\" fill=\"#555\">{}</text>",
                    H - B,
                    xp + 3.0,
                    T + 12.0,
                    esc(label)
                );
            }
        }
        // Lines.
        for (k, s) in self.series.iter().enumerate() {
            let stride = s.points.len().div_ceil(2000).max(1);
            let mut d = String::new();
            let mut pen = false;
            for (i, &(x, y)) in s.points.iter().enumerate() {
                if i % stride != 0 && i + 1 != s.points.len() {
                    continue;
                }
                if !(x.is_finite() && ok(y)) {
                    pen = false;
                    continue;
                }
                let _ = write!(
                    d,
                    "{}{:.1},{:.1} ",
                    if pen { "L" } else { "M" },
                    px(x),
                    py(ty(y))
                );
                pen = true;
            }
            let dash = if s.dashed {
                r#" stroke-dasharray="6,4""#
            } else {
                ""
            };
            let _ = writeln!(
                o,
                r#"<path d="{}" fill="none" stroke="{}" stroke-width="1.4"{dash}/>"#,
                d.trim_end(),
                s.color
            );
            let ly = T + 10.0 + 18.0 * k as f64;
            let _ = writeln!(
                o,
                r#"<line x1="{}" y1="{ly}" x2="{}" y2="{ly}" stroke="{}" stroke-width="2"{dash}/><text x="{}" y="{}">{}</text>"#,
                W - R + 12.0,
                W - R + 40.0,
                s.color,
                W - R + 46.0,
                ly + 4.0,
                esc(&s.label)
            );
        }
        o.push_str("</svg>\n");
        o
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
