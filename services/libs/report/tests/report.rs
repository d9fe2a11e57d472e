//! Pages of fixture episodes (a real task world stepped under a deterministic command and written
//! as the recorder writes it, `mate_export::fixture`): every section is there, the page loads
//! nothing from outside, a manifest beside the episode gives the EAIS figure, and a folder's
//! index lists every episode and the file it could not read.

use std::path::{Path, PathBuf};

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mate-report-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn fixture(dir: &Path, id: &str, seed: u64, ticks: u64) -> PathBuf {
    let path = dir.join(format!("{id}.mcap"));
    mate_export::fixture::write_episode(&path, id, "bottle-handoff", seed, ticks, 0..ticks, None)
        .expect("fixture");
    path
}

/// Nothing in the page is fetched: no script, no external reference, only inline SVG.
fn assert_self_contained(html: &str) {
    for banned in [
        "<script", "<link", "<img", "<iframe", "src=", "url(", "@import",
    ] {
        assert!(!html.contains(banned), "the page holds `{banned}`");
    }
    let without_ns = html.replace(r#"xmlns="http://www.w3.org/2000/svg""#, "");
    assert!(!without_ns.contains("http://") && !without_ns.contains("https://"));
    assert!(html.contains("Content-Security-Policy"));
}

#[test]
fn an_episode_page_has_every_section_and_loads_nothing() {
    let dir = temp_dir("episode");
    let file = fixture(&dir, "ep-a", 1, 120);
    let out = dir.join("report.html");
    let report =
        mate_report::episode_report(std::slice::from_ref(&file), &out, None).expect("report");
    let html = std::fs::read_to_string(&out).expect("page");
    assert_eq!(report.bytes, html.len());
    assert_eq!(report.ticks, 120);
    for id in ["header", "stages", "contacts", "commands", "paths", "eais"] {
        assert!(
            html.contains(&format!(r#"<section id="{id}">"#)),
            "section {id}"
        );
    }
    assert_self_contained(&html);
    let p = &report.plotted;
    // Two robots walking: a base path each, status bands (fresh and every fifth tick held).
    assert_eq!(p.path_points, 240, "{p:?}");
    assert!(p.status_spans >= 2 * 23, "{p:?}");
    assert_eq!(p.footprints, 2, "the table and the side table");
    let scene = mate_scene::load_scene("bottle-handoff").expect("scene");
    assert_eq!(p.stages_planned, scene.stages.len());
    assert_eq!(p.eais, "no_manifest");
    assert!(html.contains("no manifest"));
    assert!(html.contains("bottle-handoff"));
    assert!(html.contains("partner") && html.contains("focal"));
    // One <svg> per figure: stages, contacts, age, status, paths.
    assert_eq!(html.matches("<svg").count(), 5);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_manifest_beside_the_episode_gives_its_weights() {
    let dir = temp_dir("manifest");
    let file = fixture(&dir, "ep-m", 2, 200);
    let (eais, _) = mate_eais_worker::manifest_for_files(
        std::slice::from_ref(&file),
        &mate_eais::Params::default(),
    )
    .expect("manifest");
    mate_eais_worker::write_manifest(&dir.join("manifest.json"), &eais).expect("write");
    let out = dir.join("r.html");
    let report =
        mate_report::episode_report(std::slice::from_ref(&file), &out, None).expect("report");
    assert_eq!(report.plotted.eais, "plan");
    let windows: usize = eais.episodes.iter().map(|e| e.windows.len()).sum();
    assert!(windows > 0);
    assert_eq!(report.plotted.eais_windows, windows);
    let html = std::fs::read_to_string(&out).expect("page");
    assert_eq!(html.matches("<svg").count(), 5 + eais.episodes.len());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_folder_index_lists_every_episode_and_what_it_could_not_read() {
    let dir = temp_dir("folder");
    fixture(&dir, "ep-1", 1, 60);
    fixture(&dir, "ep-2", 2, 80);
    std::fs::write(dir.join("broken.mcap"), b"not an mcap file").expect("write");
    let out = dir.join("site").join("index.html");
    let mut calls = 0;
    let report = mate_report::folder_report(&dir, &out, |_, _| calls += 1).expect("index");
    assert_eq!(report.episodes.len(), 2);
    assert_eq!(report.skipped.len(), 1);
    assert!(report.skipped[0].files[0].ends_with("broken.mcap"));
    assert!(!report.skipped[0].reason.is_empty());
    assert_eq!(calls, 3);
    let index = std::fs::read_to_string(&out).expect("index");
    assert_self_contained(&index);
    for e in &report.episodes {
        assert!(e.output.starts_with(dir.join("site")));
        let page = std::fs::read_to_string(&e.output).expect("page");
        assert!(page.contains(r#"href="index.html""#), "a page links back");
        let name = e.output.file_name().and_then(|n| n.to_str()).expect("name");
        assert!(index.contains(&format!(r#"href="{name}""#)));
    }
    assert_eq!(report.tasks.len(), 1);
    assert_eq!(report.tasks[0].episodes, 2);
    assert!(index.contains("broken.mcap"));
    // Fixture episodes have no end event: no success, outcome unknown.
    assert_eq!(report.efficiency.sim_yield, Some(0.0));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_file_that_is_not_an_episode_is_an_error_naming_it() {
    let dir = temp_dir("bad");
    let bad = dir.join("x.mcap");
    std::fs::write(&bad, b"\x89MCAP0\r\n garbage").expect("write");
    let err = mate_report::episode_report(std::slice::from_ref(&bad), &dir.join("o.html"), None)
        .expect_err("not an episode");
    assert!(mate_report::error_chain(&err).contains("x.mcap"));
    assert!(!dir.join("o.html").exists());
    let _ = std::fs::remove_dir_all(dir);
}
