//! Recorded files: `mate inspect`, `verify`, `recover` (the recorder's file checks), `replay
//! --check` (the authority's tick semantics re-run) and `eais` (the EAIS worker's manifest).

use clap::Args;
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
}

impl Replay {
    pub fn run(self) -> anyhow::Result<()> {
        anyhow::ensure!(
            self.check,
            "only `mate replay --check <file>` is implemented"
        );
        let report = mate_authority::replay::replay_check(&self.file)?;
        println!("{report}");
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
}

impl Recover {
    pub fn run(self) -> anyhow::Result<()> {
        let out = self
            .out
            .unwrap_or_else(|| self.file.with_extension("recovered.mcap"));
        let verdict = mate_recorder::verify::recover(&self.file, &out)?;
        println!("{}", out.display());
        print!("{verdict}");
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
}

impl Eais {
    pub fn run(self) -> anyhow::Result<()> {
        let files = mate_eais_worker::episode_files(&self.inputs)?;
        anyhow::ensure!(!files.is_empty(), "no episode files in {:?}", self.inputs);
        let (eais, flat) = mate_eais_worker::manifest_for_files_with_progress(
            &files,
            &mate_eais::Params::default(),
            |done, total| {
                // A progress line on stderr, redrawn in place; quiet for tiny datasets.
                if total >= 20 && (done % 10 == 0 || done == total) {
                    eprint!("\rreading episodes {done}/{total}");
                    if done == total {
                        eprintln!();
                    }
                }
            },
        )?;
        mate_eais_worker::write_manifest(&self.output, &eais)?;
        if let Some(path) = self.uniform {
            mate_eais_worker::write_manifest(&path, &flat)?;
        }
        let windows: usize = eais.episodes.iter().map(|e| e.windows.len()).sum();
        println!(
            "{}: {} episodes, {} robot entries, {} weighted windows",
            self.output.display(),
            files.len(),
            eais.episodes.len(),
            windows
        );
        Ok(())
    }
}
