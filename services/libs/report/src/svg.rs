//! A small SVG plotting module: linear scales with round tick values, a [`Chart`] that maps data
//! coordinates to pixels and draws axes, polylines, rectangles, markers and labels into an inline
//! `<svg>` element, and [`escape`] for every text that reaches the markup.
//!
//! Written here rather than taken from `plotters`: the report needs five kinds of figure
//! (lines, step bands, timelines, x–y paths with rectangles, stems), and a hand-written module of
//! a few hundred lines costs no build time and no dependency (docs/decisions/0035).
//!
//! Non-finite values never reach the markup: a polyline breaks at a NaN or infinite point, a
//! rectangle or marker with a non-finite coordinate is skipped, and ranges are computed over the
//! finite values only ([`extent`]).

use std::fmt::Write as _;

/// `text` with `&`, `<`, `>`, `"` and `'` replaced by their entities: safe inside an element and
/// inside a quoted attribute. Names in a recording (task, roles, bodies, reasons) are data, never
/// markup.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c if c.is_control() && c != '\n' && c != '\t' => out.push('\u{fffd}'),
            c => out.push(c),
        }
    }
    out
}

/// The smallest and largest finite value of `values`; `None` when there is none.
pub fn extent(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// A step of 1, 2 or 5 times a power of ten, near `span / target` (`target` ≥ 1 intervals).
fn nice_step(span: f64, target: usize) -> f64 {
    let raw = span / target.max(1) as f64;
    let magnitude = 10f64.powf(raw.log10().floor());
    let fraction = raw / magnitude;
    // A little slack: 1.2 / 6 is 0.20000000000000004 and must give a step of 0.2.
    let fraction = fraction * (1.0 - 1e-9);
    let nice = if fraction <= 1.0 {
        1.0
    } else if fraction <= 2.0 {
        2.0
    } else if fraction <= 5.0 {
        5.0
    } else {
        10.0
    };
    nice * magnitude
}

/// An axis range that holds `[lo, hi]`, widened to round values (multiples of a 1-2-5 step with
/// about `target` intervals). A degenerate or non-finite range becomes a unit-wide one around
/// its value (around 0 when nothing is finite), so an empty or constant series still has axes.
pub fn nice_range(lo: f64, hi: f64, target: usize) -> (f64, f64) {
    let (lo, hi) = match (lo.is_finite(), hi.is_finite()) {
        (true, true) if lo <= hi => (lo, hi),
        (true, true) => (hi, lo),
        (true, false) => (lo, lo),
        (false, true) => (hi, hi),
        (false, false) => (0.0, 0.0),
    };
    if hi - lo < 1e-12 * lo.abs().max(1.0) {
        return (lo - 0.5, hi + 0.5);
    }
    let step = nice_step(hi - lo, target);
    (
        round_to_step((lo / step).floor() * step, step),
        round_to_step((hi / step).ceil() * step, step),
    )
}

/// `v` rounded to the decimals of `step` (one more), so that `3 × 0.2` is `0.6`.
fn round_to_step(v: f64, step: f64) -> f64 {
    let decimals = (-step.log10().floor()).max(0.0) + 1.0;
    if decimals > 12.0 {
        return v;
    }
    let scale = 10f64.powf(decimals);
    let rounded = (v * scale).round() / scale;
    // -0 prints as 0.
    if rounded == 0.0 { 0.0 } else { rounded }
}

/// Round tick values inside `[lo, hi]`, about `target` intervals apart.
pub fn ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return Vec::new();
    }
    let step = nice_step(hi - lo, target);
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last)
        .take(1000)
        .map(|i| round_to_step(i as f64 * step, step))
        .collect()
}

/// A tick value as a short label: no trailing zeros, at most 3 decimals.
pub fn tick_label(v: f64) -> String {
    if v.abs() >= 1e5 || (v != 0.0 && v.abs() < 1e-3) {
        return format!("{v:.1e}");
    }
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

/// A linear map from data values `[lo, hi]` to pixels `[px_lo, px_hi]` (`px_hi < px_lo` for a
/// y axis that grows upwards).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scale {
    /// Data value at `px_lo`.
    pub lo: f64,
    /// Data value at `px_hi`.
    pub hi: f64,
    /// Pixel of `lo`.
    pub px_lo: f64,
    /// Pixel of `hi`.
    pub px_hi: f64,
}

impl Scale {
    /// The pixel of `v` (values outside the range map outside the pixel range).
    pub fn map(&self, v: f64) -> f64 {
        let span = self.hi - self.lo;
        if span == 0.0 {
            return self.px_lo;
        }
        self.px_lo + (v - self.lo) / span * (self.px_hi - self.px_lo)
    }

    /// The pixel of `v`, held inside the pixel range.
    pub fn map_clamped(&self, v: f64) -> f64 {
        let (a, b) = if self.px_lo <= self.px_hi {
            (self.px_lo, self.px_hi)
        } else {
            (self.px_hi, self.px_lo)
        };
        self.map(v).clamp(a, b)
    }
}

/// Empty space around the plot area (px), for the axes' labels.
#[derive(Debug, Clone, Copy)]
pub struct Margins {
    /// Left (y tick labels).
    pub left: f64,
    /// Right.
    pub right: f64,
    /// Top.
    pub top: f64,
    /// Bottom (x tick labels and axis label).
    pub bottom: f64,
}

impl Default for Margins {
    fn default() -> Self {
        Margins {
            left: 56.0,
            right: 16.0,
            top: 10.0,
            bottom: 36.0,
        }
    }
}

/// One figure: a plot area with its scales, and the SVG elements drawn into it so far.
#[derive(Debug, Clone)]
pub struct Chart {
    width: f64,
    height: f64,
    /// The x scale (data → px).
    pub x: Scale,
    /// The y scale (data → px).
    pub y: Scale,
    class: String,
    body: String,
    elements: usize,
    integer_x: bool,
}

fn px(v: f64) -> String {
    // One decimal is finer than a pixel and keeps the page small.
    let s = format!("{v:.1}");
    s.strip_suffix(".0").map_or(s.clone(), str::to_owned)
}

impl Chart {
    /// A `width` × `height` px figure whose plot area shows `x` and `y` (data ranges, as given:
    /// call [`nice_range`] first for round ends).
    pub fn new(width: f64, height: f64, margins: Margins, x: (f64, f64), y: (f64, f64)) -> Self {
        let (x0, x1) = (
            margins.left,
            (width - margins.right).max(margins.left + 1.0),
        );
        let (y0, y1) = (
            (height - margins.bottom).max(margins.top + 1.0),
            margins.top,
        );
        Chart {
            width,
            height,
            x: Scale {
                lo: x.0,
                hi: x.1,
                px_lo: x0,
                px_hi: x1,
            },
            y: Scale {
                lo: y.0,
                hi: y.1,
                px_lo: y0,
                px_hi: y1,
            },
            class: "chart".into(),
            body: String::new(),
            elements: 0,
            integer_x: false,
        }
    }

    /// A figure whose x and y ranges get the same metres per pixel (a map seen from above): the
    /// ranges are widened around their centres until both fit at one scale.
    pub fn equal_aspect(
        width: f64,
        height: f64,
        margins: Margins,
        x: (f64, f64),
        y: (f64, f64),
    ) -> Self {
        let area_w = (width - margins.left - margins.right).max(1.0);
        let area_h = (height - margins.top - margins.bottom).max(1.0);
        let per_px = ((x.1 - x.0) / area_w).max((y.1 - y.0) / area_h);
        let per_px = if per_px.is_finite() && per_px > 0.0 {
            per_px
        } else {
            1.0 / area_w
        };
        let (cx, cy) = ((x.0 + x.1) / 2.0, (y.0 + y.1) / 2.0);
        let (hx, hy) = (per_px * area_w / 2.0, per_px * area_h / 2.0);
        Chart::new(
            width,
            height,
            margins,
            (cx - hx, cx + hx),
            (cy - hy, cy + hy),
        )
    }

    /// Sets the CSS class of the `<svg>` element (default `chart`).
    pub fn class(mut self, class: &str) -> Self {
        self.class = class.to_owned();
        self
    }

    /// Only whole numbers as x tick values (counts, episode numbers).
    pub fn integer_x(mut self) -> Self {
        self.integer_x = true;
        self
    }

    /// Elements drawn with data so far (lines, rectangles, markers; not axes or labels).
    pub fn elements(&self) -> usize {
        self.elements
    }

    fn area(&self) -> (f64, f64, f64, f64) {
        (
            self.x.px_lo,
            self.y.px_hi,
            self.x.px_hi - self.x.px_lo,
            self.y.px_lo - self.y.px_hi,
        )
    }

    /// The frame, grid lines and tick labels of both axes, and the axis labels.
    pub fn axes(&mut self, x_label: &str, y_label: &str) {
        self.x_axis(x_label);
        let (x, _, w, _) = self.area();
        for v in ticks(self.y.lo.min(self.y.hi), self.y.lo.max(self.y.hi), 5) {
            let py = self.y.map(v);
            let _ = write!(
                self.body,
                r#"<line class="grid" x1="{}" y1="{y}" x2="{}" y2="{y}"/><text class="tick" x="{}" y="{}" text-anchor="end">{}</text>"#,
                px(x),
                px(x + w),
                px(x - 5.0),
                px(py + 3.5),
                escape(&tick_label(v)),
                y = px(py),
            );
        }
        self.y_label(y_label);
    }

    /// The frame, vertical grid lines and tick labels of the x axis, and its label.
    pub fn x_axis(&mut self, x_label: &str) {
        let (x, y, w, h) = self.area();
        let _ = write!(
            self.body,
            r#"<rect class="frame" x="{}" y="{}" width="{}" height="{}"/>"#,
            px(x),
            px(y),
            px(w),
            px(h)
        );
        for v in ticks(self.x.lo.min(self.x.hi), self.x.lo.max(self.x.hi), 8) {
            if self.integer_x && v.fract() != 0.0 {
                continue;
            }
            let px_x = self.x.map(v);
            let _ = write!(
                self.body,
                r#"<line class="grid" x1="{x}" y1="{}" x2="{x}" y2="{}"/><text class="tick" x="{x}" y="{}" text-anchor="middle">{}</text>"#,
                px(y),
                px(y + h),
                px(y + h + 14.0),
                escape(&tick_label(v)),
                x = px(px_x),
            );
        }
        if !x_label.is_empty() {
            let _ = write!(
                self.body,
                r#"<text class="label" x="{}" y="{}" text-anchor="middle">{}</text>"#,
                px(x + w / 2.0),
                px(self.height - 4.0),
                escape(x_label)
            );
        }
    }

    fn y_label(&mut self, y_label: &str) {
        if y_label.is_empty() {
            return;
        }
        let (_, y, _, h) = self.area();
        let _ = write!(
            self.body,
            r#"<text class="label" transform="translate(12 {}) rotate(-90)" text-anchor="middle">{}</text>"#,
            px(y + h / 2.0),
            escape(y_label)
        );
    }

    /// Row labels of a categorical y axis: `labels[i]` at the centre of row `i` (rows are the
    /// y data interval `[i, i + 1]`), with a separating line between rows.
    pub fn row_labels(&mut self, labels: &[String]) {
        let (x, _, w, _) = self.area();
        for (i, label) in labels.iter().enumerate() {
            let centre = self.y.map(i as f64 + 0.5);
            let _ = write!(
                self.body,
                r#"<text class="row" x="{}" y="{}" text-anchor="end">{}</text>"#,
                px(x - 6.0),
                px(centre + 4.0),
                escape(label)
            );
            if i > 0 {
                let _ = write!(
                    self.body,
                    r#"<line class="sep" x1="{}" y1="{y}" x2="{}" y2="{y}"/>"#,
                    px(x),
                    px(x + w),
                    y = px(self.y.map(i as f64)),
                );
            }
        }
    }

    /// A polyline through `points` (data coordinates), broken at every non-finite point; a run
    /// of one point is drawn as a dot. Returns the number of points drawn.
    pub fn polyline(&mut self, points: &[(f64, f64)], class: &str, title: &str) -> usize {
        let mut drawn = 0;
        let mut run: Vec<(f64, f64)> = Vec::new();
        let flush = |run: &mut Vec<(f64, f64)>, body: &mut String| {
            match run.len() {
                0 => {}
                1 => {
                    let _ = write!(
                        body,
                        r#"<circle class="{}" cx="{}" cy="{}" r="1.5"/>"#,
                        escape(class),
                        px(run[0].0),
                        px(run[0].1)
                    );
                }
                _ => {
                    let pts: Vec<String> = run
                        .iter()
                        .map(|(x, y)| format!("{},{}", px(*x), px(*y)))
                        .collect();
                    let _ = write!(
                        body,
                        r#"<polyline class="{}" points="{}"/>"#,
                        escape(class),
                        pts.join(" ")
                    );
                }
            }
            run.clear();
        };
        let _ = write!(self.body, "<g><title>{}</title>", escape(title));
        for &(x, y) in points {
            if x.is_finite() && y.is_finite() {
                run.push((self.x.map(x), self.y.map(y)));
                drawn += 1;
            } else {
                flush(&mut run, &mut self.body);
            }
        }
        flush(&mut run, &mut self.body);
        self.body.push_str("</g>");
        if drawn > 0 {
            self.elements += 1;
        }
        drawn
    }

    /// A rectangle from data `(x0, y0)` to `(x1, y1)` (either order) with a hover title; skipped
    /// (false) when a coordinate is not finite.
    pub fn rect(
        &mut self,
        (x0, y0): (f64, f64),
        (x1, y1): (f64, f64),
        class: &str,
        title: &str,
    ) -> bool {
        if ![x0, y0, x1, y1].iter().all(|v| v.is_finite()) {
            return false;
        }
        let (a, b) = (self.x.map(x0), self.x.map(x1));
        let (c, d) = (self.y.map(y0), self.y.map(y1));
        let _ = write!(
            self.body,
            r#"<rect class="{}" x="{}" y="{}" width="{}" height="{}"><title>{}</title></rect>"#,
            escape(class),
            px(a.min(b)),
            px(c.min(d)),
            px((a - b).abs().max(1.2)),
            px((c - d).abs().max(1.2)),
            escape(title)
        );
        self.elements += 1;
        true
    }

    /// A dot of `r` px at data `(x, y)`; skipped (false) when not finite.
    pub fn dot(&mut self, (x, y): (f64, f64), r: f64, class: &str, title: &str) -> bool {
        if !(x.is_finite() && y.is_finite()) {
            return false;
        }
        let _ = write!(
            self.body,
            r#"<circle class="{}" cx="{}" cy="{}" r="{}"><title>{}</title></circle>"#,
            escape(class),
            px(self.x.map(x)),
            px(self.y.map(y)),
            px(r),
            escape(title)
        );
        self.elements += 1;
        true
    }

    /// A vertical line across the plot area at data `x` with a hover title; skipped (false) when
    /// not finite.
    pub fn vline(&mut self, x: f64, class: &str, title: &str) -> bool {
        if !x.is_finite() {
            return false;
        }
        let (_, y, _, h) = self.area();
        let _ = write!(
            self.body,
            r#"<line class="{}" x1="{x}" y1="{}" x2="{x}" y2="{}"><title>{}</title></line>"#,
            escape(class),
            px(y),
            px(y + h),
            escape(title),
            x = px(self.x.map(x)),
        );
        self.elements += 1;
        true
    }

    /// Text at data `(x, y)` (pixel offsets `dx`, `dy`); skipped when not finite.
    pub fn text(&mut self, (x, y): (f64, f64), (dx, dy): (f64, f64), class: &str, text: &str) {
        if !(x.is_finite() && y.is_finite()) {
            return;
        }
        let _ = write!(
            self.body,
            r#"<text class="{}" x="{}" y="{}">{}</text>"#,
            escape(class),
            px(self.x.map(x) + dx),
            px(self.y.map(y) + dy),
            escape(text)
        );
    }

    /// "no data" in the middle of the plot area.
    pub fn no_data(&mut self, what: &str) {
        let (x, y, w, h) = self.area();
        let _ = write!(
            self.body,
            r#"<text class="nodata" x="{}" y="{}" text-anchor="middle">{}</text>"#,
            px(x + w / 2.0),
            px(y + h / 2.0 + 4.0),
            escape(what)
        );
    }

    /// The `<svg>` element, sized in px and scalable (`viewBox`), with `aria-label`.
    pub fn finish(self, label: &str) -> String {
        format!(
            r#"<svg xmlns="http://www.w3.org/2000/svg" class="{}" viewBox="0 0 {w} {h}" width="{w}" height="{h}" role="img" aria-label="{}">{}</svg>"#,
            escape(&self.class),
            escape(label),
            self.body,
            w = px(self.width),
            h = px(self.height),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_with_markup_are_escaped() {
        assert_eq!(
            escape(r#"<script>a&b "c" 'd'"#),
            "&lt;script&gt;a&amp;b &quot;c&quot; &#39;d&#39;"
        );
        let mut chart = Chart::new(200.0, 100.0, Margins::default(), (0.0, 1.0), (0.0, 1.0));
        chart.row_labels(&["<b>robot</b>".into()]);
        chart.rect((0.0, 0.0), (1.0, 1.0), "x\"y", "</title><script>");
        let svg = chart.finish("a<b");
        assert!(!svg.contains("<b>"), "{svg}");
        assert!(!svg.contains("<script>"), "{svg}");
        assert!(svg.contains("&lt;b&gt;robot&lt;/b&gt;"));
        assert!(svg.contains(r#"aria-label="a&lt;b""#));
        assert!(svg.contains(r#"class="x&quot;y""#));
    }

    #[test]
    fn control_characters_do_not_reach_the_markup() {
        assert_eq!(escape("a\u{0}b"), "a\u{fffd}b");
    }

    #[test]
    fn ranges_hold_the_data_at_round_ends() {
        assert_eq!(nice_range(0.3, 9.7, 5), (0.0, 10.0));
        assert_eq!(nice_range(-0.26, 0.74, 5), (-0.4, 0.8));
        let (lo, hi) = nice_range(1234.0, 1299.0, 5);
        assert!(
            lo <= 1234.0 && hi >= 1299.0 && hi - lo <= 100.0,
            "{lo} {hi}"
        );
    }

    #[test]
    fn a_constant_or_empty_range_gets_a_unit_wide_axis() {
        assert_eq!(nice_range(3.0, 3.0, 5), (2.5, 3.5));
        assert_eq!(nice_range(f64::NAN, f64::NAN, 5), (-0.5, 0.5));
        assert_eq!(nice_range(f64::NAN, 2.0, 5), (1.5, 2.5));
        assert_eq!(nice_range(5.0, 1.0, 4), (1.0, 5.0));
    }

    #[test]
    fn extent_skips_non_finite_values() {
        assert_eq!(
            extent([f64::NAN, 2.0, f64::INFINITY, -1.0, f64::NEG_INFINITY]),
            Some((-1.0, 2.0))
        );
        assert_eq!(extent([f64::NAN]), None);
        assert_eq!(extent(Vec::<f64>::new()), None);
    }

    #[test]
    fn ticks_are_round_and_inside_the_range() {
        assert_eq!(ticks(0.0, 10.0, 5), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        assert_eq!(
            ticks(-0.4, 0.8, 6),
            vec![-0.4, -0.2, 0.0, 0.2, 0.4, 0.6, 0.8]
        );
        assert!(ticks(1.0, 1.0, 5).is_empty());
        assert!(ticks(f64::NAN, 1.0, 5).is_empty());
        assert_eq!(tick_label(0.30000000000000004), "0.3");
        assert_eq!(tick_label(-0.0), "0");
        assert_eq!(tick_label(22.5), "22.5");
    }

    #[test]
    fn scales_map_ends_to_pixels_and_y_grows_upwards() {
        let chart = Chart::new(
            300.0,
            200.0,
            Margins {
                left: 50.0,
                right: 10.0,
                top: 10.0,
                bottom: 40.0,
            },
            (0.0, 10.0),
            (0.0, 1.0),
        );
        assert_eq!(chart.x.map(0.0), 50.0);
        assert_eq!(chart.x.map(10.0), 290.0);
        assert_eq!(chart.y.map(0.0), 160.0);
        assert_eq!(chart.y.map(1.0), 10.0);
        assert_eq!(chart.x.map_clamped(20.0), 290.0);
    }

    #[test]
    fn equal_aspect_gives_both_axes_one_scale() {
        let chart = Chart::equal_aspect(400.0, 200.0, Margins::default(), (0.0, 1.0), (0.0, 4.0));
        let per_px_x = (chart.x.hi - chart.x.lo) / (chart.x.px_hi - chart.x.px_lo);
        let per_px_y = (chart.y.hi - chart.y.lo) / (chart.y.px_lo - chart.y.px_hi);
        assert!((per_px_x - per_px_y).abs() < 1e-12, "{per_px_x} {per_px_y}");
        assert!(chart.y.lo <= 0.0 && chart.y.hi >= 4.0);
        assert!(chart.x.lo <= 0.0 && chart.x.hi >= 1.0);
    }

    #[test]
    fn polylines_break_at_nan_and_skip_it() {
        let mut chart = Chart::new(200.0, 100.0, Margins::default(), (0.0, 4.0), (0.0, 4.0));
        let drawn = chart.polyline(
            &[
                (0.0, 0.0),
                (1.0, 1.0),
                (2.0, f64::NAN),
                (3.0, 3.0),
                (4.0, 4.0),
            ],
            "line",
            "age",
        );
        assert_eq!(drawn, 4);
        let svg = chart.finish("t");
        assert_eq!(svg.matches("<polyline").count(), 2, "{svg}");
        assert!(!svg.contains("NaN"), "{svg}");
        let mut chart = Chart::new(200.0, 100.0, Margins::default(), (0.0, 4.0), (0.0, 4.0));
        assert!(!chart.rect((0.0, f64::NAN), (1.0, 1.0), "r", ""));
        assert!(!chart.dot((f64::INFINITY, 0.0), 2.0, "d", ""));
        assert!(!chart.vline(f64::NAN, "v", ""));
        assert_eq!(chart.elements(), 0);
        assert!(!chart.finish("t").contains("NaN"));
    }

    #[test]
    fn an_empty_series_draws_axes_and_says_no_data() {
        let (lo, hi) = nice_range(f64::NAN, f64::NAN, 5);
        let mut chart = Chart::new(200.0, 100.0, Margins::default(), (lo, hi), (lo, hi));
        chart.axes("time (s)", "age (ms)");
        assert_eq!(chart.polyline(&[], "line", "none"), 0);
        chart.no_data("no commands");
        assert_eq!(chart.elements(), 0);
        let svg = chart.finish("empty");
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>"));
        assert!(svg.contains("no commands"));
        assert!(svg.contains("age (ms)"));
        assert!(!svg.contains("<polyline"));
    }
}
