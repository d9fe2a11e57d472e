//! One episode's page: the header and five figures (stage timeline per role, contacts and grasps
//! per robot, command age and status per robot, base paths from above, EAIS weights), each an
//! inline SVG drawn by [`crate::svg`], in one HTML file with its style sheet inline and a
//! Content-Security-Policy that forbids loading anything: the page opens the same from a laptop,
//! a cluster's shared disk or an e-mail attachment, with no network.

use crate::model::{Eais, EpisodeView, Mark, Span, Status};
use crate::svg::{Chart, Margins, escape, extent, nice_range};
use serde::Serialize;
use std::fmt::Write as _;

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

fn stage_section(view: &EpisodeView, counts: &mut Counts) -> String {
    // One row per role that a stage is tested on, in scene order; stages without a role on a
    // row of their own.
    let mut rows: Vec<Option<String>> = Vec::new();
    for (_, role) in &view.stage_plan {
        if !rows.contains(role) {
            rows.push(role.clone());
        }
    }
    for s in &view.stages {
        if !rows.contains(&s.role) {
            rows.push(s.role.clone());
        }
    }
    let label = |role: &Option<String>| -> String {
        match role {
            Some(role) => {
                let robots: Vec<String> = view
                    .robots
                    .iter()
                    .filter(|r| &r.role == role)
                    .map(|r| format!("r{}", r.index))
                    .collect();
                if robots.is_empty() {
                    role.clone()
                } else {
                    format!("{role} ({})", robots.join(","))
                }
            }
            None => "task".into(),
        }
    };
    let labels: Vec<String> = rows.iter().map(label).collect();
    let n = labels.len().max(1);
    let height = 34.0 * n as f64 + 50.0;
    let mut chart = time_chart(view, height, rows_margins(), (n as f64, 0.0));
    chart.x_axis("sim time (s)");
    chart.row_labels(&labels);
    // Each stage: the span its role worked on it (from the previous stage of the role, or the
    // start) and a marker where it was reached.
    for (row, role) in rows.iter().enumerate() {
        let mut from = 0u64;
        for s in view.stages.iter().filter(|s| &s.role == role) {
            let y = row as f64;
            chart.rect(
                (view.secs(from), y + 0.22),
                (view.secs(s.tick), y + 0.78),
                "work",
                &format!(
                    "{} (stage {}): {} → {}",
                    s.name,
                    s.index,
                    fmt_secs(view.secs(from)),
                    fmt_secs(view.secs(s.tick))
                ),
            );
            chart.dot(
                (view.secs(s.tick), y + 0.5),
                5.0,
                "reach",
                &format!(
                    "stage {} `{}` reached at tick {} ({})",
                    s.index,
                    s.name,
                    s.tick,
                    fmt_secs(view.secs(s.tick))
                ),
            );
            chart.text((view.secs(s.tick), y + 0.5), (-4.0, -9.0), "stage", &s.name);
            from = s.tick;
        }
    }
    chart.vline(
        view.sim_secs(),
        "end",
        &format!("end: {} {}", view.outcome, view.reason),
    );
    if rows.is_empty() {
        chart.no_data("no stages in this task");
    }
    counts.stages_reached = view.stages.len();
    counts.stages_planned = view.stage_plan.len();
    let missing: Vec<&str> = view
        .stage_plan
        .iter()
        .filter(|(name, _)| !view.stages.iter().any(|s| &s.name == name))
        .map(|(name, _)| name.as_str())
        .collect();
    let mut out = String::from(r#"<section id="stages"><h2>Stage timeline</h2>"#);
    let _ = write!(
        out,
        r#"<p class="note">{} of {} stages reached (<code>StageReached</code> on <code>/world/events</code>); a bar is the time its role spent on the stage since its previous one.{}</p>"#,
        view.stages.len(),
        view.stage_plan.len(),
        if missing.is_empty() {
            String::new()
        } else {
            format!(" Not reached: {}.", escape(&missing.join(", ")))
        }
    );
    out.push_str(&chart.finish("stage timeline per role"));
    out.push_str("</section>");
    out
}

fn marks_into(chart: &mut Chart, marks: &[Mark], view: &EpisodeView, y: f64) -> usize {
    let mut n = 0;
    for m in marks {
        let class = if m.kind.starts_with("safe_hold") || m.kind == "fell" {
            "mark mark-hold"
        } else {
            "mark"
        };
        let x = view.secs(m.tick);
        n += usize::from(chart.rect(
            (x, y + 0.15),
            (x, y + 0.85),
            class,
            &format!("tick {}: {}", m.tick, m.text),
        ));
    }
    n
}

fn spans_into(
    chart: &mut Chart,
    spans: &[Span],
    view: &EpisodeView,
    y: f64,
    class: &str,
    what: &str,
) -> usize {
    let mut n = 0;
    for s in spans {
        n += usize::from(chart.rect(
            (view.secs(s.start), y + 0.25),
            (view.secs(s.end), y + 0.8),
            class,
            &format!(
                "{what} {}: {} → {}",
                s.label,
                fmt_secs(view.secs(s.start)),
                fmt_secs(view.secs(s.end))
            ),
        ));
    }
    n
}

fn contact_section(view: &EpisodeView, counts: &mut Counts) -> String {
    // Rows: per robot, its events, each hand's grasps, then each body it touched.
    enum Row<'a> {
        Events(&'a [Mark]),
        Grasp(&'a [Span]),
        Touch(&'a [Span]),
    }
    let mut rows: Vec<(String, Row)> = Vec::new();
    for r in &view.robots {
        rows.push((format!("r{} events", r.index), Row::Events(&r.marks)));
        for (hand, spans) in &r.grasps {
            rows.push((format!("r{} {hand} hand holds", r.index), Row::Grasp(spans)));
        }
        for (other, spans) in &r.contacts {
            rows.push((format!("r{} ↔ {other}", r.index), Row::Touch(spans)));
        }
    }
    let labels: Vec<String> = rows.iter().map(|(l, _)| l.clone()).collect();
    let n = labels.len().max(1);
    let mut chart = time_chart(
        view,
        24.0 * n as f64 + 46.0,
        rows_margins(),
        (n as f64, 0.0),
    );
    chart.x_axis("sim time (s)");
    chart.row_labels(&labels);
    for (i, (_, row)) in rows.iter().enumerate() {
        let y = i as f64;
        match row {
            Row::Events(marks) => {
                counts.event_marks += marks_into(&mut chart, marks, view, y);
            }
            Row::Grasp(spans) => {
                counts.grasp_spans += spans_into(&mut chart, spans, view, y, "grasp", "holds");
            }
            Row::Touch(spans) => {
                counts.contact_spans += spans_into(&mut chart, spans, view, y, "touch", "touching");
            }
        }
    }
    for m in &view.marks {
        chart.vline(view.secs(m.tick), "end", &m.text);
    }
    if counts.contact_spans + counts.grasp_spans + counts.event_marks == 0 {
        chart.no_data("no contacts or grasps");
    }
    let floor: Vec<String> = view
        .robots
        .iter()
        .map(|r| format!("r{} {}", r.index, r.floor_contact_ticks))
        .collect();
    let mut out = String::from(r#"<section id="contacts"><h2>Contacts and grasps</h2>"#);
    let _ = write!(
        out,
        r#"<p class="note">Intervals from <code>WorldState.contacts</code> (a link of the robot touching the body) and <code>WorldState.grasps</code> (the grasp assist holding it); markers from <code>ContactChange</code>, <code>GraspChange</code>, <code>SafeHold</code> and <code>RobotFell</code> events. Floor contacts are left out (ticks on the floor: {}).</p>"#,
        escape(&floor.join(", "))
    );
    out.push_str(&legend(&[
        ("#e08a1e", "grasp (held)".into()),
        ("#4c9f70", "touching".into()),
        ("#16202e", "event".into()),
        ("#c0392b", "safe hold / fall".into()),
    ]));
    out.push_str(&chart.finish("contacts and grasps per robot"));
    out.push_str("</section>");
    out
}

fn command_section(view: &EpisodeView, counts: &mut Counts) -> String {
    let series: Vec<(u32, Vec<(f64, f64)>)> = view
        .robots
        .iter()
        .map(|r| {
            let pts: Vec<(f64, f64)> = r
                .age_ms
                .iter()
                .enumerate()
                .map(|(t, a)| (view.secs(t as u64), *a))
                .collect();
            (r.index, decimate(&pts, MAX_LINE_POINTS))
        })
        .collect();
    let hi = extent(series.iter().flat_map(|(_, p)| p.iter().map(|(_, y)| *y)));
    let (lo, hi) = match hi {
        Some((_, hi)) => nice_range(0.0, hi, 5),
        None => (0.0, 1.0),
    };
    let mut chart = time_chart(
        view,
        230.0,
        Margins {
            left: 150.0,
            ..Margins::default()
        },
        (lo, hi),
    );
    chart.axes("sim time (s)", "command age (ms)");
    for (r, pts) in &series {
        counts.command_age_points += chart.polyline(
            pts,
            &robot_class(*r),
            &format!("robot {r} command age (ms)"),
        );
    }
    if counts.command_age_points == 0 {
        chart.no_data("no command ages recorded");
    }
    let labels: Vec<String> = view
        .robots
        .iter()
        .map(|r| format!("r{} {}", r.index, r.role))
        .collect();
    let n = labels.len().max(1);
    let mut bands = time_chart(
        view,
        26.0 * n as f64 + 44.0,
        rows_margins(),
        (n as f64, 0.0),
    );
    bands.x_axis("sim time (s)");
    bands.row_labels(&labels);
    for (i, r) in view.robots.iter().enumerate() {
        for (status, span) in
            crate::model::runs(r.status.iter().map(|s| Some(*s)), |s| s.name().to_owned())
        {
            let y = i as f64;
            counts.status_spans += usize::from(bands.rect(
                (view.secs(span.start), y + 0.18),
                (view.secs(span.end), y + 0.82),
                status.class(),
                &format!(
                    "robot {}: {} ticks {}–{} ({} → {})",
                    r.index,
                    span.label,
                    span.start,
                    span.end.saturating_sub(1),
                    fmt_secs(view.secs(span.start)),
                    fmt_secs(view.secs(span.end))
                ),
            ));
        }
    }
    let mut out = String::from(r#"<section id="commands"><h2>Command age and status</h2>"#);
    out.push_str(r#"<p class="note">Age of the command applied at each tick (<code>RobotState.command_age_nanos</code>: authority clock at apply minus the command's sent time on that clock; meaningful in realtime) and how it was obtained (<code>RobotState.command_status</code>).</p>"#);
    let robot_items: Vec<(&str, String)> = view
        .robots
        .iter()
        .map(|r| {
            (
                ROBOT_COLORS[(r.index % 8) as usize],
                format!("robot {} ({})", r.index, r.role),
            )
        })
        .collect();
    out.push_str(&legend(&robot_items));
    out.push_str(&chart.finish("command age per robot"));
    let colors = ["#3aa365", "#e0a800", "#7f9cc4", "#c0392b", "#d5d9e0"];
    let status_items: Vec<(&str, String)> = Status::ALL
        .iter()
        .zip(colors)
        .map(|(s, c)| {
            let ticks: usize = view
                .robots
                .iter()
                .map(|r| r.status.iter().filter(|x| *x == s).count())
                .sum();
            (c, format!("{} ({ticks} ticks)", s.name()))
        })
        .collect();
    out.push_str(&legend(&status_items));
    out.push_str(&bands.finish("command status per robot"));
    out.push_str("</section>");
    out
}

fn path_section(view: &EpisodeView, counts: &mut Counts) -> String {
    let xs = view
        .robots
        .iter()
        .flat_map(|r| r.path_m.iter().map(|p| p.0))
        .chain(
            view.footprints
                .iter()
                .flat_map(|f| [f.center_m.0 - f.half_m.0, f.center_m.0 + f.half_m.0]),
        )
        .chain(
            view.object_paths_m
                .values()
                .flat_map(|p| p.iter().map(|q| q.0)),
        );
    let ys = view
        .robots
        .iter()
        .flat_map(|r| r.path_m.iter().map(|p| p.1))
        .chain(
            view.footprints
                .iter()
                .flat_map(|f| [f.center_m.1 - f.half_m.1, f.center_m.1 + f.half_m.1]),
        )
        .chain(
            view.object_paths_m
                .values()
                .flat_map(|p| p.iter().map(|q| q.1)),
        );
    let (x0, x1) = extent(xs).map_or((-1.0, 1.0), |(a, b)| (a - 0.3, b + 0.3));
    let (y0, y1) = extent(ys).map_or((-1.0, 1.0), |(a, b)| (a - 0.3, b + 0.3));
    let mut chart = Chart::equal_aspect(
        WIDTH,
        460.0,
        Margins {
            left: 56.0,
            right: 16.0,
            top: 10.0,
            bottom: 36.0,
        },
        (x0, x1),
        (y0, y1),
    );
    chart.axes("world x (m)", "world y (m)");
    for f in &view.footprints {
        let (cx, cy) = f.center_m;
        let (hx, hy) = f.half_m;
        if chart.rect(
            (cx - hx, cy - hy),
            (cx + hx, cy + hy),
            "foot",
            &format!("{} (static)", f.name),
        ) {
            counts.footprints += 1;
        }
        chart.text((cx, cy), (-3.0 * f.name.len() as f64, 4.0), "foot", &f.name);
    }
    for (name, path) in &view.object_paths_m {
        counts.object_points += chart.polyline(
            &decimate(path, MAX_LINE_POINTS),
            "obj",
            &format!("{name} path"),
        );
        if let Some(&end) = path
            .iter()
            .rev()
            .find(|p| p.0.is_finite() && p.1.is_finite())
        {
            chart.text(end, (5.0, -5.0), "foot", name);
        }
    }
    for r in &view.robots {
        let class = robot_class(r.index);
        counts.path_points += chart.polyline(
            &decimate(&r.path_m, MAX_LINE_POINTS),
            &class,
            &format!("robot {} ({}) base path", r.index, r.role),
        );
        if let Some(&start) = r.path_m.iter().find(|p| p.0.is_finite() && p.1.is_finite()) {
            chart.dot(
                start,
                5.0,
                &format!("{class} start"),
                &format!("robot {} start", r.index),
            );
        }
        if let Some(&end) = r
            .path_m
            .iter()
            .rev()
            .find(|p| p.0.is_finite() && p.1.is_finite())
        {
            chart.dot(end, 3.0, &class, &format!("robot {} end", r.index));
            chart.text(end, (6.0, 12.0), "stage", &format!("r{}", r.index));
        }
    }
    if counts.path_points == 0 {
        chart.no_data("no base poses");
    }
    let mut out = String::from(r#"<section id="paths"><h2>Base paths from above</h2>"#);
    out.push_str(r#"<p class="note">x–y of each robot's base (<code>RobotState.world_from_base</code>), circle at the start; free objects and articulated parts dashed (<code>WorldState.bodies</code>); grey boxes: the scene's static geometry. Equal scale on both axes.</p>"#);
    let robot_items: Vec<(&str, String)> = view
        .robots
        .iter()
        .map(|r| {
            (
                ROBOT_COLORS[(r.index % 8) as usize],
                format!("robot {} ({})", r.index, r.role),
            )
        })
        .chain(std::iter::once(("#6b7280", "objects".to_owned())))
        .chain(std::iter::once(("#d8dde6", "static geometry".to_owned())))
        .collect();
    out.push_str(&legend(&robot_items));
    out.push_str(&chart.finish("base paths from above"));
    out.push_str("</section>");
    out
}

fn eais_section(view: &EpisodeView, counts: &mut Counts) -> String {
    let mut out = String::from(r#"<section id="eais"><h2>EAIS weights</h2>"#);
    match &view.eais {
        Eais::NoManifest => {
            counts.eais = "no_manifest".into();
            out.push_str(r#"<p class="note">no manifest: no <code>manifest.json</code> beside the episode (<code>mate eais &lt;dir&gt; -o manifest.json</code> computes one).</p>"#);
        }
        Eais::Unreadable { path, reason } => {
            counts.eais = "unreadable".into();
            let _ = write!(
                out,
                r#"<p class="note">the manifest <code>{}</code> cannot be read: {}</p>"#,
                escape(path),
                escape(reason)
            );
        }
        Eais::NotInManifest { path } => {
            counts.eais = "not_in_manifest".into();
            let _ = write!(
                out,
                r#"<p class="note">the manifest <code>{}</code> has no entry for this episode.</p>"#,
                escape(path)
            );
        }
        Eais::Plan {
            path,
            horizon,
            robots,
        } => {
            counts.eais = "plan".into();
            let _ = write!(
                out,
                r#"<p class="note">Window weights <i>w</i> of every candidate start (stems at the window's first frame; the window covers {horizon} frames) and the manifest's events (ticks at the top), from <code>{}</code>.</p>"#,
                escape(path)
            );
            let categories = [
                "acquisition",
                "release",
                "lead",
                "transition",
                "progress",
                "resume",
                "uniform",
            ];
            let colors = [
                "#c0392b", "#e67e22", "#8e44ad", "#2980b9", "#7f8c8d", "#16a085", "#95a5a6",
            ];
            let items: Vec<(&str, String)> = categories
                .iter()
                .zip(colors)
                .map(|(c, col)| (col, (*c).to_owned()))
                .collect();
            out.push_str(&legend(&items));
            let hi = extent(robots.iter().flat_map(|r| r.windows.iter().map(|w| w.2)))
                .map_or(1.0, |(_, h)| h);
            let (lo, hi) = nice_range(0.0, hi * 1.08, 4);
            for r in robots {
                let _ = write!(
                    out,
                    r#"<p class="note"><b>robot {}</b>: {} frames, {} eligible starts, {} windows with w &gt; 0, {} draws planned, ESS fraction {:.3}</p>"#,
                    r.robot,
                    r.frames,
                    r.eligible,
                    r.windows.len(),
                    r.planned,
                    r.ess_fraction
                );
                let mut chart = time_chart(
                    view,
                    190.0,
                    Margins {
                        left: 150.0,
                        ..Margins::default()
                    },
                    (lo, hi),
                );
                chart.axes("sim time of the window start (s)", "weight w");
                for (t, m, w, category) in &r.windows {
                    let (t, m, w) = (*t, *m, *w);
                    let x = view.secs(t as u64);
                    let title = format!("t={t} ({}) m={m} w={w:.4} {category}", fmt_secs(x));
                    if chart.rect((x, 0.0), (x, w), &format!("w-{category}"), &title) {
                        counts.eais_windows += 1;
                    }
                }
                for (frame, kind) in &r.events {
                    chart.rect(
                        (view.secs(*frame as u64), hi * 0.94),
                        (view.secs(*frame as u64), hi),
                        "ev",
                        &format!("event {kind} at frame {frame}"),
                    );
                }
                if r.windows.is_empty() {
                    chart.no_data("no window with w > 0");
                }
                out.push_str(&chart.finish(&format!("EAIS weights robot {}", r.robot)));
            }
        }
    }
    out.push_str("</section>");
    out
}

/// The page of one episode, and what it plotted.
pub fn render(view: &EpisodeView, back_link: Option<&str>) -> (String, Counts) {
    let mut counts = Counts::default();
    let mut html = head(&format!("{} · {}", view.task, view.episode_id));
    html.push_str(&header(view));
    html.push_str(&stage_section(view, &mut counts));
    html.push_str(&contact_section(view, &mut counts));
    html.push_str(&command_section(view, &mut counts));
    html.push_str(&path_section(view, &mut counts));
    html.push_str(&eais_section(view, &mut counts));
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
