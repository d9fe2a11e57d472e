//! Recorded episodes drawn for people (`mate report`): one self-contained HTML page per episode
//! — the header (task, seed, mode, outcome and reason, ticks, robots and roles), the stage
//! timeline per role, contacts and grasps per robot, command age and status per robot, base
//! paths from above over the scene's static footprints, and the EAIS weights of the manifest
//! beside the episode — and an index page for a folder (success per task, episode lengths,
//! collection efficiency) linking to the pages it writes beside it.
//!
//! Pages are plain HTML with inline SVG ([`svg`], a small plotting module of our own) and an
//! inline style sheet, no script, and a Content-Security-Policy that loads nothing: they open
//! with no network. Episodes are read by `mate_export::episode` (the export's reader: the files
//! of one episode merged, the episode checked complete) plus one pass over the events
//! ([`read`]); see docs/decisions/0035-episode-report.md for why.

pub mod index;
pub mod model;
pub mod page;
pub mod read;
pub mod svg;

pub use index::{Efficiency, Skipped, TaskSummary};
pub use model::EpisodeView;
pub use page::Counts;

use mate_export::episode::{EpisodeError, read_episodes};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Why a report was not written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The episode cannot be read whole.
    #[error("cannot report {path}")]
    Episode {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: EpisodeError,
    },
    /// The folder cannot be listed.
    #[error("cannot list {path}")]
    List {
        /// The folder.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The folder holds no `*.mcap` file.
    #[error("no episode file (*.mcap) in {path}")]
    NoEpisodes {
        /// The folder.
        path: PathBuf,
    },
    /// A page cannot be written.
    #[error("cannot write {path}")]
    Write {
        /// The page.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

/// One page written.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeReport {
    /// The page.
    pub output: PathBuf,
    /// Episode id.
    pub episode_id: String,
    /// Task.
    pub task: String,
    /// Outcome.
    pub outcome: String,
    /// Ticks.
    pub ticks: u64,
    /// Page size (bytes).
    pub bytes: usize,
    /// What each section plotted.
    pub plotted: Counts,
}

/// A folder's index written, with its episodes' pages.
#[derive(Debug, Clone, Serialize)]
pub struct FolderReport {
    /// The index page.
    pub output: PathBuf,
    /// Index page size (bytes).
    pub bytes: usize,
    /// Success per task.
    pub tasks: Vec<TaskSummary>,
    /// Collection efficiency.
    pub efficiency: Efficiency,
    /// The episode pages.
    pub episodes: Vec<EpisodeReport>,
    /// Episodes not read, with the reason.
    pub skipped: Vec<Skipped>,
}

fn write(path: &Path, html: &str) -> Result<(), ReportError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| ReportError::Write {
            path: path.to_owned(),
            source,
        })?;
    }
    std::fs::write(path, html).map_err(|source| ReportError::Write {
        path: path.to_owned(),
        source,
    })
}

/// The chain of `err`'s causes in one line (`a: b: c`).
pub fn error_chain(err: &dyn std::error::Error) -> String {
    let mut text = err.to_string();
    let mut source = err.source();
    while let Some(cause) = source {
        text.push_str(": ");
        text.push_str(&cause.to_string());
        source = cause.source();
    }
    text
}

/// A file name for an episode's page: its id with anything but `[A-Za-z0-9_.-]` replaced (an
/// id comes from a recording, never a path), and `.html`.
pub fn page_name(episode_id: &str) -> String {
    let mut name: String = episode_id
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.') {
                c
            } else {
                '_'
            }
        })
        .take(128)
        .collect();
    if name.is_empty() || name.starts_with('.') {
        name.insert(0, '_');
    }
    name + ".html"
}

/// Writes the page of the episode in `files` (one episode: an original and the `.rN` files a
/// restarted recorder resumed) to `out`. `manifest`: the EAIS manifest (default
/// `manifest.json` beside the first file).
pub fn episode_report(
    files: &[PathBuf],
    out: &Path,
    manifest: Option<&Path>,
) -> Result<EpisodeReport, ReportError> {
    let first = files.first().cloned().unwrap_or_default();
    let episode = read_episodes(files, |_, _| {})
        .into_iter()
        .next()
        .ok_or_else(|| ReportError::NoEpisodes {
            path: first.clone(),
        })?
        .map_err(|(_, source)| ReportError::Episode {
            path: first.clone(),
            source,
        })?;
    let view = read::view_of(&episode, manifest);
    let (html, plotted) = page::render(&view, None);
    write(out, &html)?;
    Ok(EpisodeReport {
        output: out.to_owned(),
        episode_id: view.episode_id.clone(),
        task: view.task.clone(),
        outcome: view.outcome.clone(),
        ticks: view.ticks,
        bytes: html.len(),
        plotted,
    })
}

/// The `*.mcap` files of `dir`, sorted by name.
pub fn episode_files(dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let entries = std::fs::read_dir(dir).map_err(|source| ReportError::List {
        path: dir.to_owned(),
        source,
    })?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    Ok(files)
}

/// Writes the index of the episodes in `dir` to `out`, and each episode's page beside it
/// (`{episode}.html`). An episode that cannot be read is listed on the index with its reason;
/// it never stops the others. `progress(episodes done, episodes)` is called after each page.
pub fn folder_report(
    dir: &Path,
    out: &Path,
    mut progress: impl FnMut(usize, usize),
) -> Result<FolderReport, ReportError> {
    let files = episode_files(dir)?;
    if files.is_empty() {
        return Err(ReportError::NoEpisodes {
            path: dir.to_owned(),
        });
    }
    let manifest = dir.join("manifest.json");
    let pages_dir = out
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    let episodes_read = read_episodes(&files, |_, _| {});
    let total = episodes_read.len();
    let mut views = Vec::new();
    let mut skipped = Vec::new();
    for (i, r) in episodes_read.into_iter().enumerate() {
        match r {
            Ok(episode) => views.push(read::view_of(&episode, Some(&manifest))),
            Err((files, err)) => skipped.push(Skipped {
                files: files.iter().map(|f| f.display().to_string()).collect(),
                reason: error_chain(&err),
            }),
        }
        progress(i + 1, total);
    }
    let index_name = out.file_name().map_or_else(
        || "index.html".to_owned(),
        |n| n.to_string_lossy().into_owned(),
    );
    let mut episodes = Vec::new();
    let mut linked = Vec::new();
    for view in &views {
        let name = page_name(&view.episode_id);
        let path = pages_dir.join(&name);
        let (html, plotted) = page::render(view, Some(&index_name));
        write(&path, &html)?;
        episodes.push(EpisodeReport {
            output: path,
            episode_id: view.episode_id.clone(),
            task: view.task.clone(),
            outcome: view.outcome.clone(),
            ticks: view.ticks,
            bytes: html.len(),
            plotted,
        });
        linked.push((view, name));
    }
    let (html, tasks, efficiency) = index::render(&dir.display().to_string(), &linked, &skipped);
    write(out, &html)?;
    Ok(FolderReport {
        output: out.to_owned(),
        bytes: html.len(),
        tasks,
        efficiency,
        episodes,
        skipped,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn page_names_are_file_names_never_paths() {
        assert_eq!(page_name("bottle-handoff-s0-1"), "bottle-handoff-s0-1.html");
        assert_eq!(page_name("../../etc/passwd"), "_.._.._etc_passwd.html");
        assert_eq!(page_name(".hidden"), "_.hidden.html");
        assert_eq!(page_name(""), "_.html");
    }
}
