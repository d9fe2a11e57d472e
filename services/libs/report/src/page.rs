//! One episode's page: the header and five figures (stage timeline per role, contacts and grasps
//! per robot, command age and status per robot, base paths from above, EAIS weights), each an
//! inline SVG drawn by [`crate::svg`], in one HTML file with its style sheet inline and a
//! Content-Security-Policy that forbids loading anything: the page opens the same from a laptop,
//! a cluster's shared disk or an e-mail attachment, with no network.

use crate::model::{Eais, EpisodeView, Mark, Span, Status};
use crate::svg::{Chart, Margins, escape, extent, nice_range};
use serde::Serialize;
use std::fmt::Write as _;

mod figures;

/// What one page plotted, per section: the `--json` summary of `mate report`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Counts {
    /// Stages reached (markers on the stage timeline).
    pub stages_reached: usize,
    /// Stages the scene has.
    pub stages_planned: usize,
    /// Contact intervals drawn (robot link touching another body, the floor left out).
    pub contact_spans: usize,
    /// Grasp intervals drawn.
    pub grasp_spans: usize,
    /// Contact, grasp, safe-hold and fall events drawn as markers.
    pub event_marks: usize,
    /// Ticks with a command age drawn, all robots together.
    pub command_age_points: usize,
    /// Command status bands drawn (runs of one status).
    pub status_spans: usize,
    /// Base path points drawn, all robots together.
    pub path_points: usize,
    /// Static footprints drawn.
    pub footprints: usize,
    /// Object path points drawn.
    pub object_points: usize,
    /// EAIS windows drawn (0 without a manifest).
    pub eais_windows: usize,
    /// `plan`, `no_manifest`, `not_in_manifest` or `unreadable`.
    pub eais: String,
}

/// Width of every figure (px).
const WIDTH: f64 = 1100.0;

/// The most points a polyline gets: longer series keep the largest value of each bucket (age
/// peaks are what a reader looks for).
const MAX_LINE_POINTS: usize = 2000;

const STYLE: &str = r#"
:root{--ink:#1d2330;--muted:#5b6475;--line:#d9dee7;--bg:#f5f7fa;--card:#fff;--accent:#1f5fa8}
*{box-sizing:border-box}
body{margin:0;background:var(--bg);color:var(--ink);font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,"DejaVu Sans",sans-serif}
header.top{background:#16202e;color:#e8edf5;padding:14px 28px;display:flex;align-items:baseline;gap:18px;flex-wrap:wrap}
header.top h1{font-size:18px;margin:0;font-weight:600}
header.top .id{font-family:ui-monospace,"DejaVu Sans Mono",monospace;font-size:12px;color:#9fb0c8}
main{max-width:1180px;margin:0 auto;padding:18px 20px 40px}
section{background:var(--card);border:1px solid var(--line);border-radius:6px;padding:14px 18px 12px;margin:0 0 16px}
h2{font-size:15px;margin:0 0 4px;font-weight:600}
p.note{margin:2px 0 8px;color:var(--muted);font-size:12.5px}
table{border-collapse:collapse;font-size:13px}
td,th{padding:3px 12px 3px 0;text-align:left;vertical-align:top}
th{color:var(--muted);font-weight:500}
table.grid td,table.grid th{border-bottom:1px solid var(--line);padding:4px 14px 4px 0}
td.num,th.num{text-align:right;font-variant-numeric:tabular-nums}
.kv{display:grid;grid-template-columns:repeat(auto-fill,minmax(250px,1fr));gap:4px 24px}
.kv div{display:flex;gap:8px}.kv b{color:var(--muted);font-weight:500;min-width:78px}
.badge{display:inline-block;padding:1px 9px;border-radius:10px;font-size:12px;font-weight:600;color:#fff;background:#7b8494}
.badge.success{background:#2e8b57}.badge.failure{background:#c0392b}.badge.completed{background:#b7791f}.badge.stopped{background:#6b7280}
code,.mono{font-family:ui-monospace,"DejaVu Sans Mono",monospace;font-size:12px}
.legend{display:flex;flex-wrap:wrap;gap:4px 16px;font-size:12px;color:var(--muted);margin:2px 0 4px}
.legend i{display:inline-block;width:12px;height:12px;border-radius:2px;margin-right:5px;vertical-align:-2px}
svg.chart{display:block;max-width:100%;height:auto;margin:4px 0}
svg text{font:11px system-ui,"DejaVu Sans",sans-serif;fill:#3b4353}
svg text.label{font-size:12px;fill:#5b6475}
svg text.row{font-size:11.5px;fill:#1d2330}
svg text.nodata{font-size:13px;fill:#8a93a3;font-style:italic}
svg text.stage{font-size:10.5px;fill:#1d2330}
svg .frame{fill:#fbfcfe;stroke:#c3cad6}
svg .grid{stroke:#e7eaf0;stroke-width:1}
svg .sep{stroke:#d9dee7;stroke-width:1}
svg .end{stroke:#16202e;stroke-width:1.2;stroke-dasharray:4 3}
svg polyline{fill:none;stroke-width:1.5;stroke-linejoin:round}
svg .r0{stroke:#1f77b4;fill:#1f77b4}svg .r1{stroke:#d62728;fill:#d62728}svg .r2{stroke:#2ca02c;fill:#2ca02c}svg .r3{stroke:#9467bd;fill:#9467bd}
svg .r4{stroke:#ff7f0e;fill:#ff7f0e}svg .r5{stroke:#17becf;fill:#17becf}svg .r6{stroke:#8c564b;fill:#8c564b}svg .r7{stroke:#e377c2;fill:#e377c2}
svg polyline.r0,svg polyline.r1,svg polyline.r2,svg polyline.r3,svg polyline.r4,svg polyline.r5,svg polyline.r6,svg polyline.r7{fill:none}
svg polyline.obj{stroke:#6b7280;stroke-dasharray:3 2;stroke-width:1.2}
svg .start{stroke:#fff;stroke-width:1.2}
svg .foot{fill:#d8dde6;stroke:#8a93a3}
svg text.foot{fill:#4b5263;stroke:none;font-size:10.5px}
svg .span{fill:#5b8fd6;stroke:none;opacity:.85}
svg .work{fill:#dfe8f6;stroke:#9db5da}
svg .reach{fill:#1f5fa8;stroke:#fff;stroke-width:1}
svg .grasp{fill:#e08a1e;stroke:none}
svg .touch{fill:#4c9f70;stroke:none;opacity:.85}
svg .mark{stroke:#16202e;stroke-width:1;fill:#16202e}
svg .mark-hold{stroke:#c0392b;stroke-width:1.5}
svg .st-fresh{fill:#3aa365}svg .st-late{fill:#e0a800}svg .st-held{fill:#7f9cc4}svg .st-hold{fill:#c0392b}svg .st-none{fill:#d5d9e0}
svg .w-acquisition{stroke:#c0392b;fill:#c0392b}svg .w-release{stroke:#e67e22;fill:#e67e22}svg .w-lead{stroke:#8e44ad;fill:#8e44ad}
svg .w-transition{stroke:#2980b9;fill:#2980b9}svg .w-progress{stroke:#7f8c8d;fill:#7f8c8d}svg .w-resume{stroke:#16a085;fill:#16a085}svg .w-uniform{stroke:#95a5a6;fill:#95a5a6}
svg line.w{stroke-width:1.6}
svg .ev{fill:#16202e;stroke:none}
footer{color:var(--muted);font-size:12px;text-align:center;margin-top:8px}
a{color:var(--accent)}
"#;

/// The page's `<head>`: no script, and a policy that loads nothing from anywhere.
pub(crate) fn head(title: &str) -> String {
    format!(
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="default-src 'none'; style-src 'unsafe-inline'; img-src data:">
<meta name="viewport" content="width=device-width,initial-scale=1">
<meta name="generator" content="mate report">
<title>{}</title><style>{STYLE}</style></head><body>"#,
        escape(title)
    )
}

fn robot_class(r: u32) -> String {
    format!("r{}", r % 8)
}

fn legend(items: &[(&str, String)]) -> String {
    let mut out = String::from(r#"<div class="legend">"#);
    for (color, label) in items {
        let _ = write!(
            out,
            r#"<span><i style="background:{color}"></i>{}</span>"#,
            escape(label)
        );
    }
    out.push_str("</div>");
    out
}

const ROBOT_COLORS: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2",
];

fn fmt_secs(s: f64) -> String {
    format!("{s:.2} s")
}

/// At most `max` points of `(x, y)`: the largest finite `y` of each bucket of consecutive points
/// (NaN when a bucket has none), so peaks survive and gaps stay gaps.
pub fn decimate(points: &[(f64, f64)], max: usize) -> Vec<(f64, f64)> {
    if points.len() <= max || max == 0 {
        return points.to_vec();
    }
    let bucket = points.len().div_ceil(max);
    points
        .chunks(bucket)
        .map(|chunk| {
            let best = chunk
                .iter()
                .filter(|(_, y)| y.is_finite())
                .max_by(|a, b| a.1.total_cmp(&b.1));
            match best {
                Some(&p) => p,
                None => (chunk[0].0, f64::NAN),
            }
        })
        .collect()
}

/// A time axis over the episode (s), with a dashed line at its end.
fn time_chart(view: &EpisodeView, height: f64, margins: Margins, y: (f64, f64)) -> Chart {
    // The last tick lasts one period: its status band and spans end at `ticks × period`.
    let end = view.secs(view.ticks).max(view.secs(1));
    Chart::new(WIDTH, height, margins, (0.0, end), y)
}

/// A time chart's margins with room for row labels on the left (plots of values per robot).
fn labelled_margins() -> Margins {
    Margins {
        left: 150.0,
        ..Margins::default()
    }
}

fn rows_margins() -> Margins {
    Margins {
        left: 150.0,
        right: 16.0,
        top: 8.0,
        bottom: 34.0,
    }
}

fn header(view: &EpisodeView) -> String {
    let mut out = String::new();
    let _ = write!(
        out,
        r#"<header class="top"><h1>{} — episode report</h1><span class="id">{}</span></header><main>"#,
        escape(&view.task),
        escape(&view.episode_id)
    );
    out.push_str(r#"<section id="header"><h2>Episode</h2><div class="kv">"#);
    let kv = |out: &mut String, k: &str, v: String| {
        let _ = write!(out, "<div><b>{}</b><span>{v}</span></div>", escape(k));
    };
    kv(&mut out, "task", escape(&view.task));
    kv(
        &mut out,
        "seed",
        view.seed.map_or("?".into(), |s| s.to_string()),
    );
    kv(&mut out, "mode", escape(&view.mode));
    kv(
        &mut out,
        "outcome",
        format!(
            r#"<span class="badge {}">{}</span>"#,
            escape(&view.outcome),
            escape(&view.outcome)
        ),
    );
    kv(
        &mut out,
        "ticks",
        format!(
            "{} ({}{})",
            view.ticks,
            fmt_secs(view.sim_secs()),
            if view.planned_ticks > 0 {
                format!(", {} planned", view.planned_ticks + 1)
            } else {
                String::new()
            }
        ),
    );
    kv(
        &mut out,
        "period",
        format!("{} ms", view.period_nanos as f64 / 1e6),
    );
    kv(
        &mut out,
        "wall",
        view.wall_secs.map_or("?".into(), fmt_secs),
    );
    kv(&mut out, "robots", view.robots.len().to_string());
    out.push_str("</div>");
    if !view.reason.is_empty() {
        let _ = write!(
            out,
            r#"<p class="note">reason: {}</p>"#,
            escape(&view.reason)
        );
    }
    out.push_str(r#"<table class="grid"><tr><th>robot</th><th>role</th><th>device</th><th class="num">applied</th><th class="num">late</th><th class="num">held ticks</th><th class="num">safe-hold ticks</th><th class="num">rejected</th><th class="num">age p50</th><th class="num">age p99</th><th class="num">age max</th></tr>"#);
    for r in &view.robots {
        let _ = write!(
            out,
            r#"<tr><td><span class="legend"><span><i style="background:{}"></i>{}</span></span></td><td>{}</td><td class="mono">{}</td>"#,
            ROBOT_COLORS[(r.index % 8) as usize],
            r.index,
            escape(&r.role),
            escape(&r.device)
        );
        match &r.stats {
            Some(s) => {
                let _ = write!(
                    out,
                    r#"<td class="num">{}</td><td class="num">{}</td><td class="num">{}</td><td class="num">{}</td><td class="num">{}</td><td class="num">{:.3} ms</td><td class="num">{:.3} ms</td><td class="num">{:.3} ms</td></tr>"#,
                    s.applied,
                    s.late,
                    s.held_ticks,
                    s.safe_hold_ticks,
                    s.rejected,
                    s.age_p50_ms,
                    s.age_p99_ms,
                    s.age_max_ms
                );
            }
            None => out.push_str(r#"<td colspan="8">no end event: no statistics</td></tr>"#),
        }
    }
    out.push_str("</table>");
    let _ = write!(
        out,
        r#"<p class="note">files: {}</p>"#,
        view.files
            .iter()
            .map(|f| format!("<code>{}</code>", escape(f)))
            .collect::<Vec<_>>()
            .join(", ")
    );
    if let Some(note) = &view.scene_note {
        let _ = write!(out, r#"<p class="note">note: {}</p>"#, escape(note));
    }
    out.push_str("</section>");
    out
}

/// The page of one episode, and what it plotted.
pub fn render(view: &EpisodeView, back_link: Option<&str>) -> (String, Counts) {
    let mut counts = Counts::default();
    let mut html = head(&format!("{} · {}", view.task, view.episode_id));
    html.push_str(&header(view));
    html.push_str(&figures::stage_section(view, &mut counts));
    html.push_str(&figures::contact_section(view, &mut counts));
    html.push_str(&figures::command_section(view, &mut counts));
    html.push_str(&figures::path_section(view, &mut counts));
    html.push_str(&figures::eais_section(view, &mut counts));
    html.push_str("<footer>");
    if let Some(link) = back_link {
        let _ = write!(html, r#"<a href="{}">← all episodes</a> · "#, escape(link));
    }
    html.push_str("written by <code>mate report</code></footer></main></body></html>\n");
    (html, counts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_peaks_and_gaps() {
        let pts: Vec<(f64, f64)> = (0..10)
            .map(|i| {
                (
                    i as f64,
                    if i == 3 {
                        9.0
                    } else if i >= 8 {
                        f64::NAN
                    } else {
                        1.0
                    },
                )
            })
            .collect();
        let d = decimate(&pts, 5);
        assert_eq!(d.len(), 5);
        assert_eq!(d[1], (3.0, 9.0));
        assert!(d[4].1.is_nan());
        assert_eq!(decimate(&pts, 100).len(), 10);
    }
}
