//! Recorded files: `mate inspect`, `verify`, `recover` (the recorder's file checks), `replay
//! --check` (the authority's tick semantics re-run) and `eais` (the EAIS worker's manifest).

use clap::Args;
use serde::Serialize;
use std::path::PathBuf;

/// `mate inspect`.
#[derive(Args)]
pub struct Inspect {
    /// The episode file.
    file: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

impl Inspect {
    pub fn run(self) -> anyhow::Result<()> {
        let inspection = mate_recorder::inspect::inspect(&self.file)?;
        if self.json {
            println!("{}", serde_json::to_string_pretty(&inspection)?);
        } else {
            print!("{inspection}");
        }
        Ok(())
    }
}

/// `mate verify`.
#[derive(Args)]
pub struct Verify {
    /// The episode's files (the original and any `.rN.mcap` written after a recorder restart).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

impl Verify {
    pub fn run(self) -> anyhow::Result<()> {
        let verdict = mate_recorder::verify::verify(&self.files)?;
        if self.json {
            println!("{}", serde_json::to_string_pretty(&verdict)?);
        } else {
            print!("{verdict}");
        }
        if !verdict.ok {
            std::process::exit(1);
        }
        Ok(())
    }
}

/// `mate replay`.
#[derive(Args)]
pub struct Replay {
    /// The episode file.
    file: PathBuf,
    /// Compare against the recording (the only mode so far); exit 1 on a mismatch.
    #[arg(long)]
    check: bool,
    /// Print JSON (the replay report and whether it is identical) instead of text.
    #[arg(long)]
    json: bool,
}

/// What `mate replay --check --json` prints: the report, and the verdict the exit status gives.
#[derive(Serialize)]
struct ReplayJson<'a> {
    #[serde(flatten)]
    report: &'a mate_authority::replay::ReplayReport,
    identical: bool,
}

impl Replay {
    pub fn run(self) -> anyhow::Result<()> {
        anyhow::ensure!(
            self.check,
            "only `mate replay --check <file>` is implemented"
        );
        let report = mate_authority::replay::replay_check(&self.file)?;
        if self.json {
            let shown = ReplayJson {
                report: &report,
                identical: report.identical(),
            };
            println!("{}", serde_json::to_string_pretty(&shown)?);
        } else {
            println!("{report}");
        }
        if !report.identical() {
            std::process::exit(1);
        }
        Ok(())
    }
}

/// `mate recover`.
#[derive(Args)]
pub struct Recover {
    /// The episode file cut short.
    file: PathBuf,
    /// Output file (default: `<file stem>.recovered.mcap` beside it).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print JSON (the file written and the verification of it) instead of text.
    #[arg(long)]
    json: bool,
}

/// What `mate recover --json` prints.
#[derive(Serialize)]
struct RecoverJson<'a> {
    out: &'a std::path::Path,
    verification: &'a mate_recorder::verify::Verification,
}

impl Recover {
    pub fn run(self) -> anyhow::Result<()> {
        let out = self
            .out
            .unwrap_or_else(|| self.file.with_extension("recovered.mcap"));
        let verdict = mate_recorder::verify::recover(&self.file, &out)?;
        if self.json {
            let shown = RecoverJson {
                out: &out,
                verification: &verdict,
            };
            println!("{}", serde_json::to_string_pretty(&shown)?);
        } else {
            println!("{}", out.display());
            print!("{verdict}");
        }
        Ok(())
    }
}

/// `mate eais`.
#[derive(Args)]
pub struct Eais {
    /// Episode files or folders of them.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// The manifest to write.
    #[arg(short, long, default_value = "manifest.json")]
    output: PathBuf,
    /// Also write the uniform-ablation manifest here.
    #[arg(long)]
    uniform: Option<PathBuf>,
    /// Print a JSON summary (files written, episodes, robot entries, windows) instead of text.
    #[arg(long)]
    json: bool,
}

/// What `mate eais` wrote (`--json`; the text line says the same).
#[derive(Serialize)]
struct EaisSummary<'a> {
    /// The manifest written.
    output: &'a std::path::Path,
    /// The uniform-ablation manifest written, if asked for.
    uniform: Option<&'a std::path::Path>,
    /// Episode files read.
    files: usize,
    /// Robot entries (one per robot of each readable episode) in the manifest.
    robot_entries: usize,
    /// Weighted windows over all entries.
    windows: usize,
    /// Draws planned over all entries (`EpisodeEntry::planned`).
    planned_draws: usize,
    /// Events found over all entries.
    events: usize,
}

impl Eais {
    pub fn run(self) -> anyhow::Result<()> {
        let files = mate_eais_worker::episode_files(&self.inputs)?;
        anyhow::ensure!(!files.is_empty(), "no episode files in {:?}", self.inputs);
        let bar = super::progress::bar(files.len() as u64, "episodes", self.json);
        let (eais, flat) = mate_eais_worker::manifest_for_files_with_progress(
            &files,
            &mate_eais::Params::default(),
            |done, _| bar.set_position(done as u64),
        )?;
        bar.finish_and_clear();
        mate_eais_worker::write_manifest(&self.output, &eais)?;
        if let Some(path) = &self.uniform {
            mate_eais_worker::write_manifest(path, &flat)?;
        }
        let summary = EaisSummary {
            output: &self.output,
            uniform: self.uniform.as_deref(),
            files: files.len(),
            robot_entries: eais.episodes.len(),
            windows: eais.episodes.iter().map(|e| e.windows.len()).sum(),
            planned_draws: eais.episodes.iter().map(|e| e.planned()).sum(),
            events: eais.episodes.iter().map(|e| e.events.len()).sum(),
        };
        if self.json {
            println!("{}", serde_json::to_string_pretty(&summary)?);
        } else {
            println!(
                "{}: {} episodes, {} robot entries, {} weighted windows",
                summary.output.display(),
                summary.files,
                summary.robot_entries,
                summary.windows
            );
        }
        Ok(())
    }
}
