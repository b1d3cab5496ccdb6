//! Percentile-distribution plots as hand-written SVG, in the style of HdrHistogram's plotter:
//! the x axis is the percentile on a log scale of 1 / (1 − q) (0 %, 90 %, 99 %, 99.9 %, …), the
//! y axis the value in µs. One panel per histogram.

use handeye_contract::latency::LogInterval;
use std::fmt::Write as _;

const WIDTH: f64 = 900.0;
const PANEL: f64 = 230.0;
const LEFT: f64 = 80.0;
const RIGHT: f64 = 24.0;
const TOP: f64 = 34.0;
const BOTTOM: f64 = 42.0;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// A "nice" tick step for a range of `span`.
fn nice_step(span: f64) -> f64 {
    if span <= 0.0 || !span.is_finite() {
        return 1.0;
    }
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let k = if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    };
    k * mag
}

fn percentile_label(decade: u32) -> String {
    // 1 - 10^-d as a percentage: 0, 90, 99, 99.9, 99.99, ...
    match decade {
        0 => "0%".into(),
        1 => "90%".into(),
        2 => "99%".into(),
        d => format!("99.{}%", "9".repeat(d as usize - 2)),
    }
}

/// The plot of `intervals` (each a histogram with its tag), summed per tag.
pub fn percentile_svg(intervals: &[LogInterval], title: &str) -> String {
    let mut tags: Vec<(String, handeye_contract::latency::Hist)> = Vec::new();
    for i in intervals {
        match tags.iter_mut().find(|(t, _)| *t == i.tag) {
            Some((_, h)) => handeye_contract::latency::add_saturating(h, &i.hist),
            None => tags.push((i.tag.clone(), i.hist.clone())),
        }
    }
    let height = TOP + PANEL * tags.len().max(1) as f64;
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{height}" viewBox="0 0 {WIDTH} {height}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(
        out,
        r#"<rect width="100%" height="100%" fill="white"/><text x="{}" y="20" font-size="15" text-anchor="middle">{}</text>"#,
        WIDTH / 2.0,
        esc(title)
    );
    for (k, (tag, h)) in tags.iter().enumerate() {
        let y0 = TOP + PANEL * k as f64;
        let (px, py) = (LEFT, y0 + 22.0);
        let (pw, ph) = (WIDTH - LEFT - RIGHT, PANEL - 22.0 - BOTTOM);
        let _ = writeln!(
            out,
            r#"<text x="{px}" y="{}" font-size="13" font-weight="bold">{} ({} values)</text>"#,
            y0 + 14.0,
            esc(tag),
            h.len()
        );
        let _ = writeln!(
            out,
            r##"<rect x="{px}" y="{py}" width="{pw}" height="{ph}" fill="none" stroke="#888"/>"##
        );
        if h.is_empty() {
            let _ = writeln!(
                out,
                r##"<text x="{}" y="{}" text-anchor="middle" fill="#888">no values recorded</text>"##,
                px + pw / 2.0,
                py + ph / 2.0
            );
            continue;
        }
        let decades = (h.len() as f64).log10().ceil().clamp(1.0, 6.0) as u32;
        let xmax = decades as f64;
        let ymax_us = h.max() as f64 / 1000.0;
        let step = nice_step(ymax_us);
        let ytop = ((ymax_us / step).ceil() * step).max(step);
        let x = |u: f64| px + pw * (u / xmax).clamp(0.0, 1.0);
        let y = |v_us: f64| py + ph * (1.0 - (v_us / ytop).clamp(0.0, 1.0));
        // Grid and labels.
        for d in 0..=decades {
            let gx = x(d as f64);
            let _ = writeln!(
                out,
                r##"<line x1="{gx:.1}" y1="{py}" x2="{gx:.1}" y2="{}" stroke="#ddd"/><text x="{gx:.1}" y="{}" text-anchor="middle">{}</text>"##,
                py + ph,
                py + ph + 14.0,
                percentile_label(d)
            );
        }
        let mut v = 0.0;
        while v <= ytop + step * 1e-9 {
            let gy = y(v);
            let _ = writeln!(
                out,
                r##"<line x1="{px}" y1="{gy:.1}" x2="{}" y2="{gy:.1}" stroke="#ddd"/><text x="{}" y="{:.1}" text-anchor="end">{}</text>"##,
                px + pw,
                px - 6.0,
                gy + 4.0,
                fmt_us(v)
            );
            v += step;
        }
        let _ = writeln!(
            out,
            r#"<text x="{}" y="{}" text-anchor="middle">percentile</text><text x="16" y="{}" text-anchor="middle" transform="rotate(-90 16 {})">µs</text>"#,
            px + pw / 2.0,
            py + ph + 30.0,
            py + ph / 2.0,
            py + ph / 2.0
        );
        // The distribution.
        let mut pts = String::new();
        for it in h.iter_quantiles(5) {
            let q = it.quantile_iterated_to();
            let u = if q >= 1.0 {
                xmax
            } else {
                (1.0 / (1.0 - q)).log10().min(xmax)
            };
            let val = it.value_iterated_to() as f64 / 1000.0;
            let _ = write!(pts, "{:.1},{:.1} ", x(u), y(val));
        }
        let _ = writeln!(
            out,
            r##"<polyline points="{}" fill="none" stroke="#1f6fb4" stroke-width="1.8"/>"##,
            pts.trim_end()
        );
    }
    out.push_str("</svg>\n");
    out
}

fn fmt_us(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.3}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handeye_contract::latency::new_histogram;
    use std::time::Duration;

    #[test]
    fn labels_and_steps() {
        assert_eq!(percentile_label(0), "0%");
        assert_eq!(percentile_label(1), "90%");
        assert_eq!(percentile_label(2), "99%");
        assert_eq!(percentile_label(4), "99.99%");
        assert_eq!(nice_step(1000.0), 200.0);
        assert_eq!(nice_step(7.0), 2.0);
    }

    #[test]
    fn svg_has_one_panel_per_tag() {
        let mut h = new_histogram();
        for v in 1..10_000u64 {
            h.record(v * 100).unwrap();
        }
        let iv = |tag: &str, h: &handeye_contract::latency::Hist| LogInterval {
            tag: tag.into(),
            start: Duration::ZERO,
            duration: Duration::from_secs(1),
            hist: h.clone(),
        };
        let svg = percentile_svg(&[iv("period", &h), iv("e2e", &new_histogram())], "t<1>");
        assert!(svg.starts_with("<svg"), "{svg}");
        assert!(svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<polyline").count(), 1);
        assert!(svg.contains("no values recorded"));
        assert!(svg.contains("99.99%") && svg.contains("t&lt;1&gt;"));
    }
}
