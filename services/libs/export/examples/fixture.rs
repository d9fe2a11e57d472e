//! Writes fixture episodes for the Python checks (`tests/python/test_lerobot_export.py`):
//! `cargo run -p mate-export --example fixture -- OUT_DIR [TICKS]` writes `ep-a.mcap` (whole),
//! `ep-b.mcap` + `ep-b.r1.mcap` (one episode in two overlapping files) of `bottle-handoff`, and
//! `ep-gap.mcap` (a tick missing: to be skipped).

use std::path::PathBuf;

fn main() {
    let mut args = std::env::args().skip(1);
    let dir = PathBuf::from(args.next().unwrap_or_else(|| "fixture-episodes".into()));
    let ticks: u64 = args.next().and_then(|t| t.parse().ok()).unwrap_or(60);
    if let Err(e) = std::fs::create_dir_all(&dir) {
        eprintln!("fixture: {}: {e}", dir.display());
        std::process::exit(1);
    }
    let task = "bottle-handoff";
    let half = ticks / 2;
    let files = [
        ("ep-a.mcap", "ep-a", 1, 0..ticks, None),
        ("ep-b.mcap", "ep-b", 2, 0..half + 5, None),
        ("ep-b.r1.mcap", "ep-b", 2, half..ticks, None),
        ("ep-gap.mcap", "ep-gap", 3, 0..ticks, Some(half)),
    ];
    for (name, id, seed, written, skip) in files {
        let path = dir.join(name);
        if let Err(e) =
            mate_export::fixture::write_episode(&path, id, task, seed, ticks, written, skip)
        {
            eprintln!(
                "fixture: {}: {}",
                path.display(),
                mate_export::video_error_chain(&e)
            );
            std::process::exit(1);
        }
    }
    println!("{}", dir.display());
}
