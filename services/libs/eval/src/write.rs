//! The report's files: `report.json` (the whole [`Report`]), `trials.csv` (one row per trial)
//! and `success.svg` (success per stage and full horizon, a self-contained bar chart).

use crate::tally::Report;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Why the report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// A file could not be written.
    #[error("cannot write {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// Writes the three files into `dir` (created if needed); returns their paths.
pub fn write_report(report: &Report, dir: &Path) -> Result<Vec<PathBuf>, WriteError> {
    let io = |path: &Path| {
        let path = path.to_owned();
        move |source| WriteError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let files = [
        ("report.json", to_json(report)),
        ("trials.csv", to_csv(report)),
        ("success.svg", to_svg(report)),
    ];
    let mut written = Vec::new();
    for (name, text) in files {
        let path = dir.join(name);
        std::fs::write(&path, text).map_err(io(&path))?;
        written.push(path);
    }
    Ok(written)
}

/// The report as pretty JSON.
pub fn to_json(report: &Report) -> String {
    serde_json::to_string_pretty(report).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}

/// One CSV field, quoted when it holds a comma, a quote or a line break.
fn field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_owned()
    }
}

/// One row per trial: `trial,seed,partner,start_tick,outcome,reason,stages_reached,sim_secs,
/// episode,handover_identical` (`start_tick` and `handover_identical` empty for full-horizon
/// trials).
pub fn to_csv(report: &Report) -> String {
    let mut out = String::from(
        "trial,seed,partner,start_tick,outcome,reason,stages_reached,sim_secs,episode,handover_identical\n",
    );
    for r in &report.results {
        let partner = r
            .trial
            .partner
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_default();
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{:.3},{},{}",
            r.trial.index,
            r.trial.seed,
            field(&partner),
            r.trial
                .start_tick
                .map(|t| t.to_string())
                .unwrap_or_default(),
            field(&r.outcome),
            field(&r.reason),
            field(&r.stages_reached.join(";")),
            r.sim_secs,
            field(&r.episode),
            r.handover_identical
                .map(|b| b.to_string())
                .unwrap_or_default()
        );
    }
    out
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Success per stage and full horizon as bars (0–100 %), with counts.
pub fn to_svg(report: &Report) -> String {
    let mut bars: Vec<(String, usize, f64)> = report
        .stages
        .iter()
        .map(|s| (s.stage.clone(), s.reached, s.rate))
        .collect();
    bars.push(("full horizon".into(), report.successes, report.success_rate));
    let (left, top, bar_w, gap, plot_h) = (48.0, 40.0, 64.0, 24.0, 200.0);
    let width = left + bars.len() as f64 * (bar_w + gap) + gap;
    let height = top + plot_h + 64.0;
    let mut svg = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="12">"#
    );
    let _ = write!(
        svg,
        r#"<text x="{left}" y="20" font-size="14">{} as {} in {}{}: success per stage ({} trials)</text>"#,
        escape(&report.policy),
        escape(&report.role),
        escape(&report.task),
        report
            .start_stage
            .as_ref()
            .map_or(String::new(), |s| format!(" from stage {}", escape(s))),
        report.trials
    );
    for pct in [0, 25, 50, 75, 100] {
        let y = top + plot_h * (1.0 - f64::from(pct) / 100.0);
        let _ = write!(
            svg,
            r##"<line x1="{left}" x2="{}" y1="{y}" y2="{y}" stroke="#ddd"/><text x="{}" y="{}" text-anchor="end">{pct}%</text>"##,
            width - gap,
            left - 6.0,
            y + 4.0
        );
    }
    for (i, (name, count, rate)) in bars.iter().enumerate() {
        let x = left + gap + i as f64 * (bar_w + gap);
        let h = plot_h * rate.clamp(0.0, 1.0);
        let fill = if i + 1 == bars.len() {
            "#2b6cb0"
        } else {
            "#90cdf4"
        };
        let _ = write!(
            svg,
            r#"<rect x="{x}" y="{}" width="{bar_w}" height="{h}" fill="{fill}"><title>{}: {count}/{}</title></rect><text x="{}" y="{}" text-anchor="middle">{count}/{}</text><text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            top + plot_h - h,
            escape(name),
            report.trials,
            x + bar_w / 2.0,
            top + plot_h - h - 4.0,
            report.trials,
            x + bar_w / 2.0,
            top + plot_h + 16.0,
            escape(name)
        );
    }
    svg.push_str("</svg>\n");
    svg
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tally::tests::result;

    fn report() -> Report {
        Report::new(
            "bottle-handoff",
            "receiver",
            "act <small>",
            None,
            &["approach".into(), "grasp".into()],
            vec![
                result(0, "success", "", &["approach", "grasp"], 20.0),
                result(
                    1,
                    "failure",
                    "dropped: bottle, \"hard\"",
                    &["approach"],
                    5.0,
                ),
            ],
        )
    }

    #[test]
    fn csv_quotes_what_needs_quoting_and_has_a_row_per_trial() {
        let csv = to_csv(&report());
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 3);
        assert_eq!(lines[1], "0,0,,,success,,approach;grasp,20.000,ep-0,");
        assert_eq!(
            lines[2],
            r#"1,1,,,failure,"dropped: bottle, ""hard""",approach,5.000,ep-1,"#
        );
    }

    #[test]
    fn the_svg_has_a_bar_per_stage_and_one_for_the_full_horizon_and_escapes_names() {
        let svg = to_svg(&report());
        assert_eq!(svg.matches("<rect").count(), 3);
        assert!(svg.contains("act &lt;small&gt;"));
        assert!(!svg.contains("<small>"));
        assert!(svg.contains(">1/2<") && svg.contains(">2/2<"));
    }

    #[test]
    fn the_files_are_written_and_the_json_reads_back() {
        let dir = std::env::temp_dir().join(format!("mate-eval-write-{}", std::process::id()));
        let files = write_report(&report(), &dir).expect("write");
        assert_eq!(files.len(), 3);
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&files[0]).expect("json"))
                .expect("parse");
        assert_eq!(json["successes"], 1);
        assert_eq!(json["stages"][0]["reached"], 2);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
