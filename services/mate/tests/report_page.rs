//! `mate report` on a real episode: `mate demo` records a scripted bottle handoff (with its EAIS
//! manifest beside it), `mate report` draws it and its folder, every section holds data (stages
//! reached, contacts, grasps, command ages and statuses, base paths over the static footprints,
//! EAIS weights), and headless Chromium, with no network, renders the page: its DOM has the
//! figures and its screenshot (kept under the test's target folder) is not blank.
//!
//! Chromium is required (`apt-get install chromium`; `.ci/run` installs it): a missing browser
//! fails the test rather than skipping it.

mod common;

use common::{MATE, temp_dir};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Runs `mate <args>`, killed after `limit`; its stdout.
fn mate(args: &[&str], limit: Duration) -> String {
    let mut child = Command::new(MATE)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .env("MATE_LOG", "warn")
        .spawn()
        .expect("spawn mate");
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            let mut out = String::new();
            if let Some(mut stdout) = child.stdout.take() {
                std::io::Read::read_to_string(&mut stdout, &mut out).expect("stdout");
            }
            assert!(status.success(), "mate {args:?} failed: {status}\n{out}");
            return out;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("mate {args:?} did not finish in {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn chromium() -> String {
    ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find(|b| {
            Command::new(b)
                .arg("--version")
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success())
        })
        .map(str::to_owned)
        .expect("Chromium must be installed for this test (`apt-get install chromium`; .ci/run installs it)")
}

/// Headless Chromium on `page` with every host name unresolvable (no network), with `mode`
/// (`--dump-dom` or `--screenshot=…`); its stdout.
fn headless(chrome: &str, profile: &Path, page: &Path, mode: &str) -> String {
    let url = format!("file://{}", page.canonicalize().expect("page").display());
    let output = Command::new(chrome)
        .args([
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-extensions",
            "--host-resolver-rules=MAP * ~NOTFOUND",
            "--hide-scrollbars",
            "--window-size=1280,3000",
            &format!("--user-data-dir={}", profile.display()),
            mode,
            &url,
        ])
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output()
        .expect("run chromium");
    assert!(output.status.success(), "chromium {mode} failed");
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// Width, height and the inflated scanlines of an 8-bit PNG (IDAT chunks through zlib).
fn png_pixels(png: &[u8]) -> (u32, u32, Vec<u8>) {
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "not a PNG");
    let (mut at, mut idat, mut size) = (8usize, Vec::new(), (0, 0));
    while at + 8 <= png.len() {
        let len = u32::from_be_bytes(png[at..at + 4].try_into().expect("len")) as usize;
        let kind = &png[at + 4..at + 8];
        let data = &png[at + 8..at + 8 + len];
        match kind {
            b"IHDR" => {
                size = (
                    u32::from_be_bytes(data[0..4].try_into().expect("w")),
                    u32::from_be_bytes(data[4..8].try_into().expect("h")),
                );
            }
            b"IDAT" => idat.extend_from_slice(data),
            b"IEND" => break,
            _ => {}
        }
        at += 12 + len;
    }
    let mut raw = Vec::new();
    std::io::Read::read_to_end(&mut flate2::read::ZlibDecoder::new(&idat[..]), &mut raw)
        .expect("inflate");
    (size.0, size.1, raw)
}

#[test]
fn a_recorded_episode_report_renders_in_headless_chromium() {
    let chrome = chromium();
    let dir = temp_dir("report");
    let out = dir.to_str().expect("utf-8").to_owned();
    mate(
        &[
            "demo",
            "--out",
            &out,
            "--seed",
            "0",
            "--task",
            "bottle-handoff",
        ],
        Duration::from_secs(300),
    );
    let episode: PathBuf = std::fs::read_dir(&dir)
        .expect("dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .expect("an episode file");
    assert!(
        dir.join("manifest.json").is_file(),
        "the demo writes its EAIS manifest"
    );

    // One episode, with the JSON summary of what was plotted.
    let page = dir.join("report.html");
    let started = Instant::now();
    let json = mate(
        &[
            "report",
            episode.to_str().expect("utf-8"),
            "-o",
            page.to_str().expect("utf-8"),
            "--json",
        ],
        Duration::from_secs(120),
    );
    let took = started.elapsed();
    let summary: serde_json::Value = serde_json::from_str(&json).expect("json summary");
    let p = &summary["plotted"];
    eprintln!(
        "report of {} ticks in {took:?}: {} bytes, {p}",
        summary["ticks"], summary["bytes"]
    );
    // Seed 0 of the handoff succeeds (README); every stage of the scene is then reached.
    assert_eq!(summary["outcome"], "success", "{summary}");
    let count = |k: &str| p[k].as_u64().unwrap_or_else(|| panic!("{k} in {p}"));
    let stages = mate_scene::load_scene("bottle-handoff")
        .expect("scene")
        .stages
        .len() as u64;
    assert_eq!(count("stages_planned"), stages);
    assert_eq!(count("stages_reached"), stages, "{p}");
    assert!(count("contact_spans") > 0, "{p}");
    assert!(
        count("grasp_spans") >= 2,
        "both robots hold the bottle: {p}"
    );
    assert!(count("event_marks") > 0, "{p}");
    assert!(count("command_age_points") > 1000, "{p}");
    assert!(count("status_spans") >= 2, "{p}");
    assert!(count("path_points") > 1000, "{p}");
    assert_eq!(count("footprints"), 2, "the table and the side table");
    assert!(count("object_points") > 0, "the bottle's path: {p}");
    assert_eq!(p["eais"], "plan");
    assert!(count("eais_windows") > 0, "{p}");

    // Text mode prints the page's path first.
    let text = mate(
        &[
            "report",
            episode.to_str().expect("utf-8"),
            "-o",
            page.to_str().expect("utf-8"),
        ],
        Duration::from_secs(120),
    );
    assert_eq!(text.lines().next(), page.to_str());

    // The folder: an index and a page per episode beside it.
    let index_json = mate(&["report", &out, "--json"], Duration::from_secs(120));
    let index: serde_json::Value = serde_json::from_str(&index_json).expect("index json");
    assert_eq!(
        index["episodes"].as_array().map(Vec::len),
        Some(1),
        "{index}"
    );
    assert_eq!(index["tasks"][0]["successes"], 1);
    assert!(
        index["efficiency"]["wall_per_success_secs"]
            .as_f64()
            .is_some_and(|s| s > 0.0)
    );
    assert!(dir.join("index.html").is_file());

    // Headless Chromium, no network: the DOM has every figure, the screenshot is not blank.
    let profile = dir.join("chrome-profile");
    let dom = headless(&chrome, &profile, &page, "--dump-dom");
    for id in ["header", "stages", "contacts", "commands", "paths", "eais"] {
        assert!(
            dom.contains(&format!(r#"id="{id}""#)),
            "section {id} in the DOM"
        );
    }
    let robots = 2;
    assert_eq!(
        dom.matches("<svg").count(),
        5 + robots,
        "five figures and one EAIS figure per robot"
    );
    assert!(
        dom.matches("<polyline").count() >= 4,
        "age lines and base paths"
    );
    let artifacts = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("report_page");
    std::fs::create_dir_all(&artifacts).expect("artifacts");
    let shot = artifacts.join("report.png");
    let _ = std::fs::remove_file(&shot);
    headless(
        &chrome,
        &profile,
        &page,
        &format!("--screenshot={}", shot.display()),
    );
    std::fs::copy(&page, artifacts.join("report.html")).expect("keep the page");
    let png = std::fs::read(&shot).expect("screenshot");
    let (w, h, raw) = png_pixels(&png);
    assert_eq!((w, h), (1280, 3000));
    // A blank page inflates to one or two byte values; a drawn one to most of them.
    let mut seen = [false; 256];
    for b in &raw {
        seen[usize::from(*b)] = true;
    }
    let distinct = seen.iter().filter(|s| **s).count();
    assert!(
        distinct > 100,
        "the screenshot looks blank: {distinct} byte values"
    );
    eprintln!("screenshot: {} ({} bytes)", shot.display(), png.len());
    let index_shot = artifacts.join("index.png");
    headless(
        &chrome,
        &profile,
        &dir.join("index.html"),
        &format!("--screenshot={}", index_shot.display()),
    );
    assert!(index_shot.is_file());
    let _ = std::fs::remove_dir_all(dir);
}
