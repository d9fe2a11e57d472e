//! A thin command line over [`mate_export::export`] for the Python checks and the benchmark,
//! until `mate export` wires the same options:
//!
//! `cargo run -p mate-export --example export -- INPUT... -o DIR [--format lerobot-v2.1|lerobot-v3]
//! [--robots focal|all] [--split 90/5/5] [--eyes none|left|stereo] [--codec h264|av1]
//! [--cameras FILE] [--no-eais] [--overwrite] [--json]`

use mate_export::{Codec, ExportOptions, Eyes, Robots};
use std::path::PathBuf;

fn main() {
    if let Err(e) = run() {
        eprintln!("export: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let mut args = std::env::args().skip(1);
    let mut inputs = Vec::new();
    let mut out = None;
    let mut json = false;
    let mut options = ExportOptions::default();
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "-o" | "--out" => out = Some(PathBuf::from(value()?)),
            "--format" => options.format = value()?.parse()?,
            "--robots" => {
                options.robots = match value()?.as_str() {
                    "all" => Robots::All,
                    _ => Robots::Focal,
                }
            }
            "--split" => options.split = value()?.parse().map_err(|e| format!("{e}"))?,
            "--eyes" => {
                options.eyes = match value()?.as_str() {
                    "none" => Eyes::None,
                    "left" => Eyes::Left,
                    _ => Eyes::Stereo,
                }
            }
            "--codec" => {
                options.codec = match value()?.as_str() {
                    "av1" => Codec::Av1,
                    _ => Codec::H264,
                }
            }
            "--cameras" => {
                let path = value()?;
                let text = std::fs::read_to_string(&path).map_err(|e| format!("{path}: {e}"))?;
                options.cameras = Some(
                    mate_renderer::rerender::CamerasFile::from_toml_str(&text)
                        .map_err(|e| format!("{path}: {e}"))?,
                );
            }
            "--workers" => options.render_workers = value()?.parse().map_err(|_| "--workers N")?,
            "--no-eais" => options.eais = false,
            "--overwrite" => options.overwrite = true,
            "--append" => options.append = true,
            "--json" => json = true,
            _ => inputs.push(PathBuf::from(a)),
        }
    }
    let out = out.ok_or("-o DIR is required")?;
    let summary = mate_export::export(&inputs, &out, &options, &mut |p| {
        if !json {
            eprint!("\r{} {}/{}   ", p.stage, p.done, p.total);
        }
    })
    .map_err(|e| mate_export::video_error_chain(&e))?;
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())?
        );
    } else {
        eprintln!();
        print!("{summary}");
    }
    Ok(())
}
