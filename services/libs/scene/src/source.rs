//! Where scene and robot files come from: the scene folder on disk when there is one
//! (`$MATE_SCENES`, else the checkout's `sim-scenes/` as built, else `/usr/share/mate/sim-scenes`),
//! else the copies of `sim-scenes/` built into the binary (`build.rs`), so an installed `mate`
//! works wherever it runs. A folder on disk always wins over the embedded copies, whole: files are
//! never mixed from both.

use std::io;
use std::path::{Path, PathBuf};

include!(concat!(env!("OUT_DIR"), "/embedded.rs"));

/// Prefix of the path an embedded file is reported under (messages, scene paths).
pub const EMBEDDED_PREFIX: &str = "<embedded sim-scenes>";

/// The folder holding scene files: `$MATE_SCENES` if set, else the repository's `sim-scenes/`
/// (as built), else `/usr/share/mate/sim-scenes` (container images). It may not exist: then the
/// embedded copies are used ([`read_scene_file`]).
pub fn scene_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("MATE_SCENES") {
        return PathBuf::from(dir);
    }
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../sim-scenes");
    if repo.is_dir() {
        return repo;
    }
    PathBuf::from("/usr/share/mate/sim-scenes")
}

/// Whether files come from the folder on disk ([`scene_dir`] exists) rather than the binary.
pub fn scene_dir_on_disk() -> bool {
    scene_dir().is_dir()
}

/// Reads a file of the scene folder by its name relative to it (`bottle-handoff.toml`,
/// `robots/g1.toml`): from [`scene_dir`] if it exists, else from the embedded copies. Returns
/// the path it is known by and its text.
pub fn read_scene_file(name: &str) -> io::Result<(PathBuf, String)> {
    if scene_dir_on_disk() {
        let path = scene_dir().join(name);
        let text = std::fs::read_to_string(&path)?;
        return Ok((path, text));
    }
    EMBEDDED
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(n, text)| (Path::new(EMBEDDED_PREFIX).join(n), (*text).to_owned()))
        .ok_or_else(|| {
            io::Error::new(
                io::ErrorKind::NotFound,
                format!(
                    "no {name} in {} (not on disk) nor among the embedded scene files",
                    scene_dir().display()
                ),
            )
        })
}

/// Names (relative to the scene folder, sorted) of the `.toml` files directly under `sub`
/// (`""` for scenes, `"robots"` for robot files), from the same source as [`read_scene_file`].
pub fn list_scene_files(sub: &str) -> Vec<String> {
    let prefix = if sub.is_empty() {
        String::new()
    } else {
        format!("{sub}/")
    };
    let mut names: Vec<String> = if scene_dir_on_disk() {
        let Ok(entries) = std::fs::read_dir(scene_dir().join(sub)) else {
            return Vec::new();
        };
        entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file() && p.extension().is_some_and(|e| e == "toml"))
            .filter_map(|p| Some(format!("{prefix}{}", p.file_name()?.to_str()?)))
            .collect()
    } else {
        EMBEDDED
            .iter()
            .map(|(n, _)| *n)
            .filter(|n| {
                n.strip_prefix(&prefix)
                    .is_some_and(|rest| !rest.contains('/'))
            })
            .map(str::to_owned)
            .collect()
    };
    names.sort();
    names
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_file_on_disk_is_embedded_byte_for_byte() {
        assert!(scene_dir_on_disk(), "tests run in the checkout");
        let mut on_disk = list_scene_files("");
        on_disk.extend(list_scene_files("robots"));
        let embedded: Vec<&str> = EMBEDDED.iter().map(|(n, _)| *n).collect();
        assert_eq!(on_disk, embedded, "build.rs embeds what the folder holds");
        for (name, text) in EMBEDDED {
            let (_, disk) = read_scene_file(name).unwrap();
            assert_eq!(&disk, text, "{name}");
        }
        assert!(embedded.contains(&"robots/g1.toml") && embedded.len() >= 6);
    }
}
