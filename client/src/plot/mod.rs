//! SVG plots, written by hand: the one place with axis, tick, grid and line code, used by the
//! two kinds of plot the client draws:
//!
//! - [`lines`]: time-series line plots (scenario runs, `log plot`), linear or log10 y;
//! - [`percentile`]: latency percentile distributions (`report --plot`).
//!
//! Why not `plotters` (docs/architecture.md): these plots need only lines, grid lines, text and
//! a legend, which plotters' SVG backend draws no better; the percentile axis (a log scale of
//! 1/(1 − q)) would need a custom coordinate type there; every committed plot in `results/`
//! would change, so that the refactoring could not be shown to change nothing (this module
//! reproduces them byte for byte); and it would add four crates for what is about 200 lines
//! here: an [`Axes`] mapping data to pixels, [`ticks`] at "nice" steps, and [`Svg`] with grid
//! lines, frames, labels and [`Svg::path`] for broken lines.

pub mod lines;
pub mod percentile;

use std::fmt::Write as _;

/// Escapes text for SVG character data.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// A "nice" tick step (1, 2 or 5 times a power of ten) giving about `target` ticks over `span`.
pub fn nice_step(span: f64, target: f64) -> f64 {
    if span <= 0.0 || !span.is_finite() {
        return 1.0;
    }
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

/// The multiples of `step` in `[lo, hi]` (`hi` with a tolerance of 1e-9 steps), ascending.
pub fn ticks(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let mut out = Vec::new();
    let mut v = (lo / step).ceil() * step;
    while v <= hi + step * 1e-9 {
        out.push(v);
        v += step;
    }
    out
}

/// A tick label with as many decimals as `step` needs.
pub fn fmt_tick(v: f64, step: f64) -> String {
    if step >= 1.0 {
        format!("{v:.0}")
    } else {
        let d = (-step.log10().floor()) as usize;
        format!("{v:.d$}")
    }
}

/// A plot area: its pixel rectangle and the data ranges it shows.
#[derive(Debug, Clone, Copy)]
pub struct Axes {
    /// Left edge, px.
    pub left: f64,
    /// Top edge, px.
    pub top: f64,
    /// Width, px.
    pub width: f64,
    /// Height, px.
    pub height: f64,
    /// Data x at the left and right edges.
    pub x: (f64, f64),
    /// Data y at the bottom and top edges.
    pub y: (f64, f64),
}

impl Axes {
    /// Pixel x of data `x`, clamped into the area.
    pub fn px(&self, x: f64) -> f64 {
        self.left + self.width * ((x - self.x.0) / (self.x.1 - self.x.0)).clamp(0.0, 1.0)
    }
    /// Pixel y of data `y`, clamped into the area.
    pub fn py(&self, y: f64) -> f64 {
        self.top + self.height * (1.0 - ((y - self.y.0) / (self.y.1 - self.y.0)).clamp(0.0, 1.0))
    }
    /// Right edge, px.
    pub fn right(&self) -> f64 {
        self.left + self.width
    }
    /// Bottom edge, px.
    pub fn bottom(&self) -> f64 {
        self.top + self.height
    }
}

/// An SVG document being written.
pub struct Svg(String);

impl Svg {
    /// A `width` × `height` document on a white background, in sans-serif at `font_size`.
    pub fn new(width: f64, height: f64, font_size: u32) -> Self {
        let mut o = String::new();
        let _ = writeln!(
            o,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="{font_size}">"#
        );
        let _ = writeln!(
            o,
            r#"<rect width="{width}" height="{height}" fill="white"/>"#
        );
        Self(o)
    }

    /// Raw SVG.
    pub fn raw(&mut self, line: &str) {
        self.0.push_str(line);
        self.0.push('\n');
    }

    /// Text at (`x`, `y`), `anchor` start/middle/end, with extra attributes (may be empty).
    pub fn text(&mut self, x: f64, y: f64, anchor: &str, attrs: &str, text: &str) {
        let anchor = match anchor {
            "start" => String::new(),
            a => format!(r#" text-anchor="{a}""#),
        };
        let _ = writeln!(
            self.0,
            r#"<text x="{x}" y="{y}"{attrs}{anchor}>{}</text>"#,
            esc(text)
        );
    }

    /// A vertical grid line at pixel `x` across `a`, labelled `label` centred at pixel `label_y`.
    pub fn vgrid(&mut self, a: &Axes, x: f64, label: &str, label_y: f64) {
        let _ = writeln!(
            self.0,
            "<line x1=\"{x:.1}\" y1=\"{}\" x2=\"{x:.1}\" y2=\"{}\" stroke=\"#ddd\"/><text x=\"{x:.1}\" y=\"{label_y}\" text-anchor=\"middle\">{}</text>",
            a.top,
            a.bottom(),
            esc(label)
        );
    }

    /// A horizontal grid line at pixel `y` across `a`, labelled `label` left of the area.
    pub fn hgrid(&mut self, a: &Axes, y: f64, label: &str) {
        let _ = writeln!(
            self.0,
            "<line x1=\"{}\" y1=\"{y:.1}\" x2=\"{}\" y2=\"{y:.1}\" stroke=\"#ddd\"/><text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>",
            a.left,
            a.right(),
            a.left - 6.0,
            y + 4.0,
            esc(label)
        );
    }

    /// The outline of `a`.
    pub fn frame(&mut self, a: &Axes, stroke: &str) {
        let _ = writeln!(
            self.0,
            "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"{stroke}\"/>",
            a.left, a.top, a.width, a.height
        );
    }

    /// The x label centred below `a` at pixel `y`, and the y label rotated at pixel `x`.
    pub fn axis_labels(&mut self, a: &Axes, x_label: &str, y: f64, y_label: &str, x: f64) {
        let mid = a.top + a.height / 2.0;
        let _ = writeln!(
            self.0,
            r#"<text x="{}" y="{y}" text-anchor="middle">{}</text>"#,
            a.left + a.width / 2.0,
            esc(x_label)
        );
        let _ = writeln!(
            self.0,
            r#"<text x="{x}" y="{mid}" text-anchor="middle" transform="rotate(-90 {x} {mid})">{}</text>"#,
            esc(y_label)
        );
    }

    /// A line through the pixel points `pts`, broken where a point is `None`; `attrs` are its
    /// stroke attributes.
    pub fn path(&mut self, pts: impl IntoIterator<Item = Option<(f64, f64)>>, attrs: &str) {
        let mut d = String::new();
        let mut pen = false;
        for p in pts {
            match p {
                Some((x, y)) => {
                    let _ = write!(d, "{}{x:.1},{y:.1} ", if pen { "L" } else { "M" });
                    pen = true;
                }
                None => pen = false,
            }
        }
        let _ = writeln!(
            self.0,
            r#"<path d="{}" fill="none" {attrs}/>"#,
            d.trim_end()
        );
    }

    /// The finished document.
    pub fn finish(mut self) -> String {
        self.0.push_str("</svg>\n");
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_ticks_and_labels() {
        assert_eq!(nice_step(1000.0, 5.0), 200.0);
        assert_eq!(nice_step(7.0, 5.0), 1.0);
        assert_eq!(nice_step(30.0, 8.0), 5.0);
        assert_eq!(nice_step(0.0, 5.0), 1.0);
        assert_eq!(ticks(0.0, 1.0, 0.25), vec![0.0, 0.25, 0.5, 0.75, 1.0]);
        assert_eq!(ticks(-0.3, 0.3, 0.2).len(), 3);
        assert_eq!(fmt_tick(0.25, 0.05), "0.25");
        assert_eq!(fmt_tick(1200.0, 200.0), "1200");
        assert_eq!(esc("a<b&c>"), "a&lt;b&amp;c&gt;");
    }

    #[test]
    fn axes_map_and_clamp() {
        let a = Axes {
            left: 10.0,
            top: 20.0,
            width: 100.0,
            height: 50.0,
            x: (0.0, 10.0),
            y: (-1.0, 1.0),
        };
        assert_eq!((a.px(0.0), a.px(5.0), a.px(99.0)), (10.0, 60.0, 110.0));
        assert_eq!((a.py(-1.0), a.py(1.0), a.py(-5.0)), (70.0, 20.0, 70.0));
        assert_eq!((a.right(), a.bottom()), (110.0, 70.0));
    }

    #[test]
    fn paths_break_at_gaps() {
        let mut s = Svg::new(10.0, 10.0, 12);
        s.path(
            [Some((1.0, 2.0)), Some((3.0, 4.0)), None, Some((5.0, 6.0))],
            r#"stroke="red""#,
        );
        let out = s.finish();
        assert!(
            out.contains(r#"<path d="M1.0,2.0 L3.0,4.0 M5.0,6.0" fill="none" stroke="red"/>"#),
            "{out}"
        );
    }
}
