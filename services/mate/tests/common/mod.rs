//! Helpers of the multi-process tests: spawn `mate` subcommands, clean up whatever happens.

#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};

/// The `mate` binary built for these tests.
pub const MATE: &str = env!("CARGO_BIN_EXE_mate");

/// Child processes killed when dropped (also when a test panics).
pub struct Procs(pub Vec<Child>);

impl Drop for Procs {
    fn drop(&mut self) {
        for child in &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// Starts `mate <args>` with warnings on stderr.
pub fn spawn(args: &[&str]) -> Child {
    Command::new(MATE)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .env("MATE_LOG", "warn")
        .spawn()
        .expect("spawn mate")
}

/// Starts `mate <args>` with its stdout captured.
pub fn spawn_captured(args: &[&str]) -> Child {
    Command::new(MATE)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .env("MATE_LOG", "warn")
        .spawn()
        .expect("spawn mate")
}

/// A fresh folder.
pub fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "mate-mp-{tag}-{}-{}",
        std::process::id(),
        mate_mesh::wall_nanos()
    ));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// A loopback endpoint on a free port.
pub fn endpoint() -> String {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .expect("port")
        .local_addr()
        .expect("addr")
        .port();
    format!("tcp/127.0.0.1:{port}")
}

/// Sends SIGTERM (what `docker stop` sends).
pub fn terminate(child: &Child) {
    let status = Command::new("kill")
        .arg("-TERM")
        .arg(child.id().to_string())
        .status()
        .expect("kill");
    assert!(status.success());
}

/// Episode files in `dir`, sorted.
pub fn mcap_files(dir: &std::path::Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    files
}

/// The recorded messages of schema `schema` (e.g. `mate.v1.WorldState`) in the episode file
/// `path`, in file order, as their bytes.
pub fn recorded(path: &std::path::Path, schema: &str) -> Vec<Vec<u8>> {
    let bytes = std::fs::read(path).expect("read");
    mcap::MessageStream::new(&bytes)
        .expect("mcap")
        .map(|m| m.expect("message"))
        .filter(|m| m.channel.schema.as_ref().is_some_and(|s| s.name == schema))
        .map(|m| m.data.into_owned())
        .collect()
}

/// The recorded world states of `path`, as their bytes (determinism checks compare them).
pub fn world_states(path: &std::path::Path) -> Vec<Vec<u8>> {
    recorded(path, "mate.v1.WorldState")
}

/// Runs `mate episode` (lockstep) of `ticks` ticks, seed `seed`, on session `session` through
/// `endpoint`, and asserts it succeeded.
pub fn episode(session: &str, endpoint: &str, seed: u64, ticks: u64) {
    let status = Command::new(MATE)
        .args(["episode", "--session", session, "--connect", endpoint])
        .args(["--seed", &seed.to_string(), "--ticks", &ticks.to_string()])
        .env("MATE_LOG", "warn")
        .status()
        .expect("episode");
    assert!(status.success());
}
