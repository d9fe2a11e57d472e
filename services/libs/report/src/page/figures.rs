//! The page's five figures, one function each: stage timeline per role, contacts and grasps per
//! robot, command age and status per robot, base paths from above, EAIS weights.

use super::*;

pub(super) fn stage_section(view: &EpisodeView, counts: &mut Counts) -> String {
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

pub(super) fn contact_section(view: &EpisodeView, counts: &mut Counts) -> String {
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

pub(super) fn command_section(view: &EpisodeView, counts: &mut Counts) -> String {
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
    let mut chart = time_chart(view, 230.0, labelled_margins(), (lo, hi));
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

pub(super) fn path_section(view: &EpisodeView, counts: &mut Counts) -> String {
    // Everything drawn sets the extent: robot and object paths, both corners of each footprint.
    let points: Vec<(f64, f64)> = view
        .robots
        .iter()
        .flat_map(|r| r.path_m.iter().copied())
        .chain(view.footprints.iter().flat_map(|f| {
            let ((cx, cy), (hx, hy)) = (f.center_m, f.half_m);
            [(cx - hx, cy - hy), (cx + hx, cy + hy)]
        }))
        .chain(view.object_paths_m.values().flat_map(|p| p.iter().copied()))
        .collect();
    let xs = points.iter().map(|p| p.0);
    let ys = points.iter().map(|p| p.1);
    let (x0, x1) = extent(xs).map_or((-1.0, 1.0), |(a, b)| (a - 0.3, b + 0.3));
    let (y0, y1) = extent(ys).map_or((-1.0, 1.0), |(a, b)| (a - 0.3, b + 0.3));
    let mut chart = Chart::equal_aspect(WIDTH, 460.0, Margins::default(), (x0, x1), (y0, y1));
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

pub(super) fn eais_section(view: &EpisodeView, counts: &mut Counts) -> String {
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
                let mut chart = time_chart(view, 190.0, labelled_margins(), (lo, hi));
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
