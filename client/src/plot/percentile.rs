//! Percentile-distribution plots (`handeyectl report --plot`), in the style of HdrHistogram's
//! plotter: the x axis is the percentile on a log scale of 1 / (1 − q) (0 %, 90 %, 99 %, 99.9 %,
//! …), the y axis the value in µs. One panel per histogram; drawn with the shared primitives of
//! [`super`].

use super::{fmt_tick, nice_step, ticks, Axes, Svg};
use handeye_contract::latency::LogInterval;

const WIDTH: f64 = 900.0;
const PANEL: f64 = 230.0;
const LEFT: f64 = 80.0;
const RIGHT: f64 = 24.0;
const TOP: f64 = 34.0;
const BOTTOM: f64 = 42.0;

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
    let mut out = Svg::new(WIDTH, height, 11);
    out.text(WIDTH / 2.0, 20.0, "middle", r#" font-size="15""#, title);
    for (k, (tag, h)) in tags.iter().enumerate() {
        let y0 = TOP + PANEL * k as f64;
        out.text(
            LEFT,
            y0 + 14.0,
            "start",
            r#" font-size="13" font-weight="bold""#,
            &format!("{tag} ({} values)", h.len()),
        );
        let decades = (h.len() as f64).log10().ceil().clamp(1.0, 6.0) as u32;
        let ymax_us = h.max() as f64 / 1000.0;
        let step = nice_step(ymax_us, 5.0);
        let a = Axes {
            left: LEFT,
            top: y0 + 22.0,
            width: WIDTH - LEFT - RIGHT,
            height: PANEL - 22.0 - BOTTOM,
            x: (0.0, decades as f64),
            y: (0.0, ((ymax_us / step).ceil() * step).max(step)),
        };
        out.frame(&a, "#888");
        if h.is_empty() {
            out.text(
                a.left + a.width / 2.0,
                a.top + a.height / 2.0,
                "middle",
                r##" fill="#888""##,
                "no values recorded",
            );
            continue;
        }
        // Grid and labels.
        for d in 0..=decades {
            out.vgrid(&a, a.px(d as f64), &percentile_label(d), a.bottom() + 14.0);
        }
        for v in ticks(0.0, a.y.1, step) {
            out.hgrid(&a, a.py(v), &fmt_tick(v, step));
        }
        out.axis_labels(&a, "percentile", a.bottom() + 30.0, "µs", 16.0);
        // The distribution.
        let xmax = a.x.1;
        let pts = h.iter_quantiles(5).map(|it| {
            let q = it.quantile_iterated_to();
            let u = if q >= 1.0 {
                xmax
            } else {
                (1.0 / (1.0 - q)).log10().min(xmax)
            };
            let val = it.value_iterated_to() as f64 / 1000.0;
            Some((a.px(u), a.py(val)))
        });
        out.path(pts, r##"stroke="#1f6fb4" stroke-width="1.8""##);
    }
    out.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use handeye_contract::latency::new_histogram;
    use std::time::Duration;

    #[test]
    fn labels() {
        assert_eq!(percentile_label(0), "0%");
        assert_eq!(percentile_label(1), "90%");
        assert_eq!(percentile_label(2), "99%");
        assert_eq!(percentile_label(4), "99.99%");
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
        assert_eq!(svg.matches("<path").count(), 1);
        assert!(svg.contains("no values recorded"));
        assert!(svg.contains("99.99%") && svg.contains("t&lt;1&gt;"));
    }
}
