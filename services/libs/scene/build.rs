//! Embeds `sim-scenes/` (every scene file and every robot file) into the crate, so a `mate`
//! installed away from its checkout still has its tasks; a folder on disk still overrides
//! (`mate_scene::scene_dir`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn toml_files(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

fn main() {
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let root = manifest.join("../../../sim-scenes");
    println!("cargo::rerun-if-changed={}", root.display());
    let mut out = String::from(
        "/// Every file of `sim-scenes/` at build time: (name relative to the folder, text).\n\
         pub(crate) const EMBEDDED: &[(&str, &str)] = &[\n",
    );
    for (sub, dir) in [("", root.clone()), ("robots/", root.join("robots"))] {
        for path in toml_files(&dir) {
            let name = path
                .file_name()
                .and_then(|n| n.to_str())
                .expect("UTF-8 file name");
            let abs = path.canonicalize().expect("file exists");
            writeln!(
                out,
                "    ({:?}, include_str!({:?})),",
                format!("{sub}{name}"),
                abs
            )
            .expect("String write");
        }
    }
    out.push_str("];\n");
    let dest =
        PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets it")).join("embedded.rs");
    std::fs::write(dest, out).expect("write embedded.rs");
}
