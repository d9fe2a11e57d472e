//! A folder's index page: every episode of the folder's files in one table (task, seed, mode,
//! outcome, ticks, sim and wall time, stages reached) linking to its own page, success per task,
//! episode lengths, and the collection efficiency of the folder, with the episodes that could not
//! be read listed with their reason.
//!
//! Collection efficiency, as this page computes it (docs/decisions/0035):
//! - **sim yield**: successful episodes' sim time / every episode's sim time;
//! - **wall per success**: the paper's amortized collection time per successful episode — per
//!   successful episode, the authority wall time from the end of the episode before it (reset
//!   and set-up included) to its own end, failed attempts' own run time excluded; an episode with
//!   no episode before it within [`SAME_SESSION_GAP_SECS`] counts its own run only; where the
//!   recording carries the authority's own measure (`EpisodeEnded.collection_nanos`, counted
//!   from the previous episode's end in the same authority session) that is used instead;
//! - **efficiency**: successful episodes' sim time / the wall time of every episode with the
//!   reset before it (sim seconds of successful data per wall second).

use crate::model::EpisodeView;
use crate::page::head;
use crate::svg::{Chart, Margins, escape, nice_range};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// A gap between one episode's end and the next one's start longer than this is not a reset
/// but another collection session.
pub const SAME_SESSION_GAP_SECS: f64 = 300.0;

/// Success per task.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TaskSummary {
    /// Task.
    pub task: String,
    /// Episodes read.
    pub episodes: usize,
    /// Successful ones.
    pub successes: usize,
    /// Mean ticks per episode.
    pub mean_ticks: f64,
    /// Sim time of every episode (s).
    pub sim_secs: f64,
    /// Sim time of the successful ones (s).
    pub success_sim_secs: f64,
}

/// The folder's collection efficiency (see the module documentation); `None` where the
/// episodes lack what it needs (no success, no wall times).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Efficiency {
    /// Successful sim time / all sim time.
    pub sim_yield: Option<f64>,
    /// Amortized wall time per successful episode (s), reset included.
    pub wall_per_success_secs: Option<f64>,
    /// Successful sim time / wall time with resets (sim s per wall s).
    pub success_sim_per_wall: Option<f64>,
    /// Wall time counted (s).
    pub wall_secs: f64,
}

/// Per episode (in start order), the wall time it accounts for: the authority's own measure
/// where the recording has it (`collection_secs`), else from the previous episode's end when that
/// is within [`SAME_SESSION_GAP_SECS`] of its start, else its own run.
fn wall_costs(views: &[&EpisodeView]) -> Vec<Option<f64>> {
    let mut order: Vec<usize> = (0..views.len()).collect();
    order.sort_by_key(|&i| views[i].start_wall_nanos.unwrap_or(u64::MAX));
    let mut costs = vec![None; views.len()];
    let mut prev_end: Option<f64> = None;
    for i in order {
        let v = views[i];
        let (Some(start), Some(run)) = (v.start_wall_nanos, v.wall_secs) else {
            continue;
        };
        let start = start as f64 / 1e9;
        let end = start + run;
        let cost = match (v.collection_secs, prev_end) {
            (Some(measured), _) => measured,
            (None, Some(p)) if start >= p && start - p <= SAME_SESSION_GAP_SECS => end - p,
            (None, _) => run,
        };
        costs[i] = Some(cost);
        prev_end = Some(prev_end.map_or(end, |p: f64| p.max(end)));
    }
    costs
}

/// The per-task table and the efficiency of `views`.
pub fn summarise(views: &[&EpisodeView]) -> (Vec<TaskSummary>, Efficiency) {
    let mut tasks: BTreeMap<String, TaskSummary> = BTreeMap::new();
    let mut ticks: BTreeMap<String, u64> = BTreeMap::new();
    for v in views {
        let t = tasks.entry(v.task.clone()).or_insert_with(|| TaskSummary {
            task: v.task.clone(),
            ..TaskSummary::default()
        });
        t.episodes += 1;
        t.sim_secs += v.sim_secs();
        if v.succeeded() {
            t.successes += 1;
            t.success_sim_secs += v.sim_secs();
        }
        *ticks.entry(v.task.clone()).or_default() += v.ticks;
    }
    for t in tasks.values_mut() {
        t.mean_ticks = ticks[&t.task] as f64 / t.episodes.max(1) as f64;
    }
    let sim: f64 = views.iter().map(|v| v.sim_secs()).sum();
    let success_sim: f64 = views
        .iter()
        .filter(|v| v.succeeded())
        .map(|v| v.sim_secs())
        .sum();
    let successes = views.iter().filter(|v| v.succeeded()).count();
    let costs = wall_costs(views);
    let wall: f64 = costs.iter().flatten().sum();
    let success_wall: f64 = views
        .iter()
        .zip(&costs)
        .filter(|(v, _)| v.succeeded())
        .filter_map(|(_, c)| *c)
        .sum();
    let successes_with_wall = views
        .iter()
        .zip(&costs)
        .filter(|(v, c)| v.succeeded() && c.is_some())
        .count();
    let eff = Efficiency {
        sim_yield: (sim > 0.0).then(|| success_sim / sim),
        wall_per_success_secs: (successes_with_wall > 0)
            .then(|| success_wall / successes_with_wall as f64),
        success_sim_per_wall: (wall > 0.0 && successes > 0).then(|| success_sim / wall),
        wall_secs: wall,
    };
    (tasks.into_values().collect(), eff)
}

/// An episode that could not be read, with its files and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Skipped {
    /// Its files.
    pub files: Vec<String>,
    /// Why.
    pub reason: String,
}

fn pct(v: Option<f64>) -> String {
    // `+ 0.0`: an empty f64 sum is -0.0.
    v.map_or("–".into(), |v| format!("{:.1} %", v * 100.0 + 0.0))
}

/// The index page over `views` (each with the file name of its page), and the skipped
/// episodes.
pub fn render(
    folder: &str,
    views: &[(&EpisodeView, String)],
    skipped: &[Skipped],
) -> (String, Vec<TaskSummary>, Efficiency) {
    let refs: Vec<&EpisodeView> = views.iter().map(|(v, _)| *v).collect();
    let (tasks, eff) = summarise(&refs);
    let mut html = head(&format!("episodes in {folder}"));
    let _ = write!(
        html,
        r#"<header class="top"><h1>Episodes — collection report</h1><span class="id">{}</span></header><main>"#,
        escape(folder)
    );
    let successes: usize = tasks.iter().map(|t| t.successes).sum();
    html.push_str(r#"<section id="summary"><h2>Summary</h2><div class="kv">"#);
    let kv = |html: &mut String, k: &str, v: String| {
        let _ = write!(html, "<div><b>{}</b><span>{v}</span></div>", escape(k));
    };
    kv(&mut html, "episodes", refs.len().to_string());
    kv(&mut html, "successes", successes.to_string());
    kv(&mut html, "skipped", skipped.len().to_string());
    kv(&mut html, "sim yield", pct(eff.sim_yield));
    kv(
        &mut html,
        "wall / success",
        eff.wall_per_success_secs
            .map_or("–".into(), |s| format!("{s:.2} s")),
    );
    kv(
        &mut html,
        "efficiency",
        eff.success_sim_per_wall.map_or("–".into(), |e| {
            format!("{e:.2} successful sim s per wall s")
        }),
    );
    html.push_str("</div>");
    html.push_str(r#"<p class="note">sim yield: successful episodes' sim time / all sim time. wall / success: authority wall time per successful episode, the reset since the previous episode's end included, failed attempts' own run excluded (the paper's amortized collection time). efficiency: successful sim time / wall time of every episode with its reset.</p>"#);
    html.push_str(r#"<table class="grid"><tr><th>task</th><th class="num">episodes</th><th class="num">successes</th><th class="num">success</th><th class="num">mean ticks</th><th class="num">sim time</th><th class="num">successful sim time</th></tr>"#);
    for t in &tasks {
        let _ = write!(
            html,
            r#"<tr><td>{}</td><td class="num">{}</td><td class="num">{}</td><td class="num">{}</td><td class="num">{:.0}</td><td class="num">{:.1} s</td><td class="num">{:.1} s</td></tr>"#,
            escape(&t.task),
            t.episodes,
            t.successes,
            pct(Some(t.successes as f64 / t.episodes.max(1) as f64)),
            t.mean_ticks,
            t.sim_secs,
            t.success_sim_secs
        );
    }
    html.push_str("</table>");

    // Success per task: a horizontal bar per task, successes then the rest.
    let labels: Vec<String> = tasks.iter().map(|t| t.task.clone()).collect();
    let n = labels.len().max(1);
    let most = tasks.iter().map(|t| t.episodes).max().unwrap_or(1) as f64;
    let (_, hi) = nice_range(0.0, most, 5);
    let margins = Margins {
        left: 170.0,
        right: 16.0,
        top: 8.0,
        bottom: 34.0,
    };
    let mut chart = Chart::new(
        1100.0,
        28.0 * n as f64 + 44.0,
        margins,
        (0.0, hi),
        (n as f64, 0.0),
    )
    .integer_x();
    chart.x_axis("episodes");
    chart.row_labels(&labels);
    for (i, t) in tasks.iter().enumerate() {
        let y = i as f64;
        chart.rect(
            (0.0, y + 0.2),
            (t.successes as f64, y + 0.8),
            "st-fresh",
            &format!("{}: {} successes", t.task, t.successes),
        );
        chart.rect(
            (t.successes as f64, y + 0.2),
            (t.episodes as f64, y + 0.8),
            "st-hold",
            &format!("{}: {} not successful", t.task, t.episodes - t.successes),
        );
    }
    if tasks.is_empty() {
        chart.no_data("no episodes");
    }
    html.push_str(r#"<div class="legend"><span><i style="background:#3aa365"></i>success</span><span><i style="background:#c0392b"></i>other outcome</span></div>"#);
    html.push_str(&chart.finish("success per task"));
    html.push_str("</section>");

    // Episode lengths: one bar per episode, coloured by outcome.
    html.push_str(r#"<section id="lengths"><h2>Episode lengths</h2>"#);
    let longest = refs.iter().map(|v| v.sim_secs()).fold(0.0, f64::max);
    let (_, top) = nice_range(0.0, longest.max(1.0), 5);
    let count = refs.len().max(1) as f64;
    let mut lengths = Chart::new(
        1100.0,
        220.0,
        Margins {
            left: 56.0,
            ..Margins::default()
        },
        (0.0, count),
        (0.0, top),
    )
    .integer_x();
    lengths.axes("episode (table order)", "sim time (s)");
    for (i, v) in refs.iter().enumerate() {
        let class = if v.succeeded() { "st-fresh" } else { "st-hold" };
        lengths.rect(
            (i as f64 + 0.15, 0.0),
            (i as f64 + 0.85, v.sim_secs()),
            class,
            &format!(
                "{} ({}): {:.2} s, {}",
                v.episode_id,
                v.task,
                v.sim_secs(),
                v.outcome
            ),
        );
    }
    if refs.is_empty() {
        lengths.no_data("no episodes");
    }
    html.push_str(&lengths.finish("episode lengths"));
    html.push_str("</section>");

    html.push_str(r#"<section id="episodes"><h2>Episodes</h2><table class="grid"><tr><th>episode</th><th>task</th><th class="num">seed</th><th>mode</th><th>outcome</th><th class="num">ticks</th><th class="num">sim time</th><th class="num">wall</th><th class="num">stages</th><th>reason</th></tr>"#);
    for (v, page) in views {
        let _ = write!(
            html,
            r#"<tr><td><a href="{}">{}</a></td><td>{}</td><td class="num">{}</td><td>{}</td><td><span class="badge {}">{}</span></td><td class="num">{}</td><td class="num">{:.2} s</td><td class="num">{}</td><td class="num">{}/{}</td><td>{}</td></tr>"#,
            escape(page),
            escape(&v.episode_id),
            escape(&v.task),
            v.seed.map_or("?".into(), |s| s.to_string()),
            escape(&v.mode),
            escape(&v.outcome),
            escape(&v.outcome),
            v.ticks,
            v.sim_secs(),
            v.wall_secs.map_or("?".into(), |w| format!("{w:.2} s")),
            v.stages.len(),
            v.stage_plan.len(),
            escape(&v.reason)
        );
    }
    html.push_str("</table></section>");
    if !skipped.is_empty() {
        html.push_str(r#"<section id="skipped"><h2>Not read</h2><table class="grid"><tr><th>files</th><th>reason</th></tr>"#);
        for s in skipped {
            let _ = write!(
                html,
                "<tr><td><code>{}</code></td><td>{}</td></tr>",
                escape(&s.files.join(", ")),
                escape(&s.reason)
            );
        }
        html.push_str("</table></section>");
    }
    html.push_str("<footer>written by <code>mate report</code></footer></main></body></html>\n");
    (html, tasks, eff)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Eais;

    fn view(task: &str, outcome: &str, ticks: u64, start_secs: f64, run_secs: f64) -> EpisodeView {
        EpisodeView {
            episode_id: format!("{task}-{start_secs}"),
            files: Vec::new(),
            task: task.into(),
            seed: Some(0),
            mode: "lockstep".into(),
            outcome: outcome.into(),
            reason: String::new(),
            ticks,
            planned_ticks: 0,
            period_nanos: 20_000_000,
            wall_secs: Some(run_secs),
            start_wall_nanos: Some((start_secs * 1e9) as u64),
            collection_secs: None,
            robots: Vec::new(),
            stage_plan: Vec::new(),
            stages: Vec::new(),
            marks: Vec::new(),
            footprints: Vec::new(),
            object_paths_m: BTreeMap::new(),
            scene_note: None,
            eais: Eais::NoManifest,
        }
    }

    #[test]
    fn efficiency_counts_resets_and_leaves_out_failed_runs() {
        // 1001 ticks = 20 s of sim time each. Success 100..110, failure 112..120, success
        // 125..135 (reset 5 s after the failure), then a success a day later (its run only).
        let a = view("t", "success", 1001, 100.0, 10.0);
        let b = view("t", "failure", 1001, 112.0, 8.0);
        let c = view("t", "success", 1001, 125.0, 10.0);
        let d = view("u", "success", 1001, 100_000.0, 4.0);
        let (tasks, eff) = summarise(&[&a, &b, &c, &d]);
        assert_eq!(tasks.len(), 2);
        assert_eq!((tasks[0].episodes, tasks[0].successes), (3, 2));
        assert_eq!(tasks[0].mean_ticks, 1001.0);
        assert_eq!(eff.sim_yield, Some(0.75));
        // a: its run 10; c: from b's end (120) to 135 = 15; d: 4.
        let per = eff.wall_per_success_secs.expect("wall");
        assert!((per - (10.0 + 15.0 + 4.0) / 3.0).abs() < 1e-9, "{per}");
        // Wall of all: a 10, b 120-110 = 10, c 15, d 4 = 39 s for 60 s of successful sim time.
        assert!((eff.wall_secs - 39.0).abs() < 1e-9);
        let e = eff.success_sim_per_wall.expect("efficiency");
        assert!((e - 60.0 / 39.0).abs() < 1e-9, "{e}");
    }

    #[test]
    fn the_authoritys_measured_collection_time_wins_over_the_gap_heuristic() {
        // The authority measured 12 s for c (its start request came 2 s after b's end); the
        // folder's gap heuristic would say 15 s.
        let a = view("t", "success", 1001, 100.0, 10.0);
        let b = view("t", "failure", 1001, 112.0, 8.0);
        let mut c = view("t", "success", 1001, 125.0, 10.0);
        c.collection_secs = Some(12.0);
        let (_, eff) = summarise(&[&a, &b, &c]);
        let per = eff.wall_per_success_secs.expect("wall");
        assert!((per - (10.0 + 12.0) / 2.0).abs() < 1e-9, "{per}");
    }

    #[test]
    fn no_success_and_no_wall_time_give_no_figure() {
        let mut a = view("t", "failure", 100, 0.0, 1.0);
        a.wall_secs = None;
        let (_, eff) = summarise(&[&a]);
        assert_eq!(eff.sim_yield, Some(0.0));
        assert_eq!(eff.wall_per_success_secs, None);
        assert_eq!(eff.success_sim_per_wall, None);
        let (_, eff) = summarise(&[]);
        assert_eq!(eff.sim_yield, None);
    }

    #[test]
    fn the_index_escapes_names_and_links_pages() {
        let mut a = view("<t>", "success", 100, 0.0, 1.0);
        a.reason = "<script>x</script>".into();
        let (html, _, _) = render("dir", &[(&a, "p&q.html".into())], &[]);
        assert!(!html.contains("<script>"));
        assert!(html.contains(r#"href="p&amp;q.html""#));
        assert!(html.contains("&lt;t&gt;"));
    }
}
