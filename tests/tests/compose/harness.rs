//! The Compose harness: images, one project per scenario, WAN shaping, reading recordings.

use mate_proto::v1;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Mutex;
use std::time::Duration;

pub(crate) static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());
pub(crate) static IMAGES: Mutex<bool> = Mutex::new(false);

pub(crate) const SESSION: &str = "compose";

pub(crate) fn repo() -> PathBuf {
    mate_tests::repo_root()
}

pub(crate) fn mate_bin() -> PathBuf {
    if let Some(path) = std::env::var_os("MATE_BIN") {
        return PathBuf::from(path);
    }
    // target/debug/deps/compose-… → target/debug/mate
    let exe = std::env::current_exe().expect("test executable");
    exe.parent()
        .and_then(Path::parent)
        .expect("target dir")
        .join("mate")
}

/// `Some(reason)` when the container tests cannot run here.
pub(crate) fn skip_reason() -> Option<String> {
    // Opt-in: `cargo test --workspace` must not start containers (root, debootstrap, minutes)
    // because a Docker engine happens to be present. `.ci/run` asks for them in a block of its own.
    if !std::env::var("MATE_DOCKER").is_ok_and(|v| v == "1") {
        return Some("the container suite is opt-in: MATE_DOCKER=1 runs it".into());
    }
    match Command::new("docker").arg("info").output() {
        Ok(out) if out.status.success() => {}
        Ok(_) => return Some("no Docker engine answers `docker info`".into()),
        Err(_) => return Some("no `docker` command".into()),
    }
    if Command::new("docker-compose")
        .arg("version")
        .output()
        .is_err()
    {
        return Some("no `docker-compose` command".into());
    }
    None
}

/// Returns `false` (after printing why) when the scenario must be skipped.
pub(crate) fn docker_ready(test: &str) -> bool {
    if let Some(reason) = skip_reason() {
        println!("SKIPPED {test}: container tests need Docker ({reason})");
        return false;
    }
    let bin = mate_bin();
    assert!(
        bin.is_file(),
        "{test}: Docker is present but there is no mate binary at {} (cargo build -p mate)",
        bin.display()
    );
    let mut built = IMAGES.lock().unwrap_or_else(|p| p.into_inner());
    if !*built {
        let out = Command::new(repo().join("deploy/docker/build-images.sh"))
            .env("MATE_BIN", &bin)
            .output()
            .expect("run build-images.sh");
        assert!(out.status.success(), "build-images.sh: {}", text(&out));
        *built = true;
    }
    true
}

pub(crate) fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

pub(crate) fn run(cmd: &mut Command) -> Output {
    cmd.output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"))
}

/// One Compose project of the mesh, taken down (volumes included) when dropped.
pub(crate) struct Mesh {
    pub(crate) project: String,
    pub(crate) tls: PathBuf,
    pub(crate) scratch: PathBuf,
}

impl Mesh {
    /// Certificates and router configs for this project, then every service up.
    pub(crate) fn up(tag: &str) -> Mesh {
        let mesh = Self::configured(tag);
        // Routers first, so that no client starts against a closed port.
        mesh.compose_ok(&["up", "-d", "router-core", "router-site"]);
        std::thread::sleep(Duration::from_secs(1));
        mesh.compose_ok(&["up", "-d"]);
        mesh
    }

    /// [`Mesh::up`] with the WAN between the routers shaped before they link, as a real WAN
    /// is: their TCP connections learn the path's round trip from their first packet. Links
    /// opened on the bare bridge and shaped afterwards keep a 0.01 ms minimum RTT in BBR (this
    /// host's default congestion control) until it expires 10 s later, when every link drops
    /// to 4 segments in flight for 200 ms at the same moment (BBR's PROBE_RTT): a stall of
    /// every lane at once that no real deployment sees at that time (deploy/README.md).
    pub(crate) fn up_shaped(
        tag: &str,
        delay_ms: f64,
        jitter_ms: f64,
        loss: f64,
    ) -> (Mesh, Shaping) {
        let mesh = Self::configured(tag);
        // The site router starts first and cannot reach the core (refused at once, so it
        // retries on its own schedule); the WAN is shaped; then the routers may link.
        mesh.compose_ok(&["up", "-d", "router-site"]);
        let refuse = "OUTPUT -p tcp --dport 7447 -j REJECT --reject-with tcp-reset";
        mesh.in_netns("router-site", &format!("iptables -I {refuse}"));
        mesh.compose_ok(&["up", "-d", "router-core"]);
        let shaping = mesh.shape_wan(delay_ms, jitter_ms, loss);
        mesh.in_netns("router-site", &format!("iptables -D {refuse}"));
        std::thread::sleep(Duration::from_secs(1));
        mesh.compose_ok(&["up", "-d"]);
        (mesh, shaping)
    }

    fn configured(tag: &str) -> Mesh {
        let scratch = mate_tests::temp_dir(&format!("compose-{tag}"));
        let tls = scratch.join("tls");
        let out = run(Command::new(repo().join("deploy/tls/gen-certs.sh")).arg(&tls));
        assert!(out.status.success(), "gen-certs.sh: {}", text(&out));
        let out = run(Command::new(mate_bin()).args([
            "acl",
            "--assignment",
            repo()
                .join("deploy/config/assignment.toml")
                .to_str()
                .expect("utf-8"),
            "--tls-dir",
            "/tls",
            "--out",
            tls.to_str().expect("utf-8"),
        ]));
        assert!(out.status.success(), "mate acl: {}", text(&out));
        Mesh {
            project: format!("mate{tag}{}", std::process::id()),
            tls,
            scratch,
        }
    }

    pub(crate) fn compose(&self, args: &[&str]) -> Output {
        run(Command::new("docker-compose")
            .arg("-f")
            .arg(repo().join("deploy/compose.yaml"))
            .args(["-p", &self.project])
            .args(args)
            .env("MATE_TLS_DIR", &self.tls)
            // The containers' log filter: MATE_LOG as set for the test, else `info`.
            .env(
                "MATE_LOG",
                std::env::var("MATE_LOG").unwrap_or_else(|_| "info".into()),
            ))
    }

    pub(crate) fn compose_ok(&self, args: &[&str]) -> String {
        let out = self.compose(args);
        assert!(
            out.status.success(),
            "docker-compose {args:?}: {}",
            text(&out)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// `mate <args>` in a throwaway console container on the core network.
    pub(crate) fn console(&self, args: &[&str]) -> Output {
        let mut all = vec!["run", "--rm", "-T", "console"];
        all.extend_from_slice(args);
        self.compose(&all)
    }

    pub(crate) fn client_args(identity: &str) -> Vec<String> {
        vec![
            "--session".into(),
            SESSION.into(),
            "--mode".into(),
            "client".into(),
            "--zenoh-config".into(),
            format!("/tls/client-{identity}.json5"),
        ]
    }

    /// Runs one episode from the console; returns `mate episode`'s output.
    pub(crate) fn episode(&self, ticks: u64, pace: &str) -> String {
        let mut args = vec![
            "episode".to_owned(),
            "--ticks".into(),
            ticks.to_string(),
            "--pace".into(),
            pace.into(),
            "--gateways".into(),
            "2".into(),
        ];
        args.extend(Self::client_args("console"));
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = self.console(&refs);
        let all = text(&out);
        assert!(out.status.success(), "mate episode: {all}\n{}", self.logs());
        all
    }

    pub(crate) fn container(&self, service: &str) -> String {
        self.compose_ok(&["ps", "-q", service]).trim().to_owned()
    }

    pub(crate) fn exec(&self, service: &str, script: &str) -> Output {
        run(Command::new("docker").args(["exec", &self.container(service), "sh", "-c", script]))
    }

    pub(crate) fn exec_ok(&self, service: &str, script: &str) -> String {
        let out = self.exec(service, script);
        assert!(out.status.success(), "{service}: {script}: {}", text(&out));
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// Runs `script` on the host inside `service`'s network namespace (host tools such as
    /// iptables; the container needs none of them).
    pub(crate) fn in_netns(&self, service: &str, script: &str) -> String {
        let pid = run(Command::new("docker").args([
            "inspect",
            "-f",
            "{{.State.Pid}}",
            &self.container(service),
        ]));
        let pid = String::from_utf8_lossy(&pid.stdout).trim().to_owned();
        let out = run(Command::new("nsenter").args([
            &format!("--net=/proc/{pid}/ns/net"),
            "sh",
            "-c",
            script,
        ]));
        assert!(
            out.status.success(),
            "{service} netns: {script}: {}",
            text(&out)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// Shapes the WAN link between the two routers, both ways: `tc netem` on each router's WAN
    /// interface where the kernel has it, else (kernels without sch_netem, such as this CI's)
    /// `deploy/wan/wan-emulate.py` on what each router receives from the other.
    pub(crate) fn shape_wan(&self, delay_ms: f64, jitter_ms: f64, loss: f64) -> Shaping {
        let pairs = [
            ("router-site", "router-core"),
            ("router-core", "router-site"),
        ];
        let netem = format!(
            "delay {delay_ms}ms {jitter_ms}ms distribution normal loss {}%",
            loss * 100.0
        );
        let mut children = Vec::new();
        let mut how = String::new();
        for (router, peer) in pairs {
            let dev = self.interface_towards(router, peer);
            let tried = self.exec(
                router,
                &format!("tc qdisc add dev {dev} root netem {netem}"),
            );
            if tried.status.success() {
                how = format!("tc netem `{netem}` on both routers' WAN interfaces");
                continue;
            }
            assert!(
                text(&tried).contains("qdisc kind is unknown"),
                "tc netem: {}",
                text(&tried)
            );
            let pid = run(Command::new("docker").args([
                "inspect",
                "-f",
                "{{.State.Pid}}",
                &self.container(router),
            ]));
            let pid = String::from_utf8_lossy(&pid.stdout).trim().to_owned();
            let mut child = Command::new("nsenter")
                .arg(format!("--net=/proc/{pid}/ns/net"))
                .arg("python3")
                .arg(repo().join("deploy/wan/wan-emulate.py"))
                .args(["--dev", &dev])
                .args(["--delay-ms", &delay_ms.to_string()])
                .args(["--jitter-ms", &jitter_ms.to_string()])
                .args(["--loss", &loss.to_string()])
                .stdout(std::process::Stdio::piped())
                .spawn()
                .expect("start wan-emulate.py");
            let mut first = String::new();
            std::io::BufRead::read_line(
                &mut std::io::BufReader::new(child.stdout.as_mut().expect("stdout")),
                &mut first,
            )
            .expect("emulator output");
            assert!(first.contains("ready"), "wan-emulate.py: {first}");
            children.push(child);
            how = format!(
                "no sch_netem in this kernel: wan-emulate.py (userspace, TUN) delaying what each \
                 router receives from the other by {delay_ms} ± {jitter_ms} ms (normal), dropping {} %",
                loss * 100.0
            );
        }
        Shaping { children, how }
    }

    /// The interface of `service` that leads to `peer`.
    pub(crate) fn interface_towards(&self, service: &str, peer: &str) -> String {
        let route = self.exec_ok(
            service,
            &format!("ip route get $(getent hosts {peer} | cut -d' ' -f1)"),
        );
        let words: Vec<&str> = route.split_whitespace().collect();
        words
            .iter()
            .position(|w| *w == "dev")
            .and_then(|i| words.get(i + 1))
            .unwrap_or_else(|| panic!("no route from {service} to {peer}: {route}"))
            .to_string()
    }

    /// Copies the recordings volume out; returns the folder.
    pub(crate) fn recordings(&self) -> PathBuf {
        let dest = self.scratch.join("recordings");
        let _ = std::fs::remove_dir_all(&dest);
        let volume = format!("{}_recordings", self.project);
        let id = run(Command::new("docker").args([
            "create",
            "-v",
            &format!("{volume}:/recordings"),
            "mate:dev",
        ]));
        assert!(id.status.success(), "docker create: {}", text(&id));
        let id = String::from_utf8_lossy(&id.stdout).trim().to_owned();
        let out = run(Command::new("docker").args([
            "cp",
            &format!("{id}:/recordings"),
            dest.to_str().expect("utf-8"),
        ]));
        let _ = run(Command::new("docker").args(["rm", "-f", &id]));
        assert!(out.status.success(), "docker cp: {}", text(&out));
        dest
    }

    pub(crate) fn logs(&self) -> String {
        let out = self.compose(&["logs", "--no-color", "--tail", "40"]);
        text(&out)
    }
}

impl Drop for Mesh {
    fn drop(&mut self) {
        // TLS link trouble seen by any service (a one-process trial saw links reset with
        // "handshake not complete" under modest load): counted from every container's log.
        let logs = text(&self.compose(&["logs", "--no-color"]));
        // MATE_COMPOSE_LOGS=DIR keeps every container's whole log as DIR/<project>.log.
        if let Some(dir) = std::env::var_os("MATE_COMPOSE_LOGS") {
            let path = PathBuf::from(dir).join(format!("{}.log", self.project));
            match std::fs::write(&path, &logs) {
                Ok(()) => println!("LOGS {}: {}", self.project, path.display()),
                Err(e) => println!(
                    "LOGS {}: cannot write {}: {e}",
                    self.project,
                    path.display()
                ),
            }
        }
        let logs = logs.to_lowercase();
        let count = |needle: &str| logs.lines().filter(|l| l.contains(needle)).count();
        println!(
            "FIGURES {}: log lines: {} \"handshake not complete\", {} mentioning \"handshake\", {} \"closed\", {} warnings, {} errors",
            self.project,
            count("handshake not complete"),
            count("handshake"),
            count("closed"),
            count(" warn"),
            count(" error"),
        );
        // The first warnings and errors themselves, for the reader of a failed run.
        for line in logs
            .lines()
            .filter(|l| l.contains(" warn") || l.contains(" error"))
            .take(30)
        {
            println!("LOG {}: {line}", self.project);
        }
        let _ = self.compose(&["down", "-v", "--remove-orphans", "-t", "5"]);
        let _ = std::fs::remove_dir_all(&self.scratch);
    }
}

/// Waits up to `limit` for container `id` to exit; returns `docker inspect`'s
/// "{running} {exit code}", e.g. "false 0".
pub(crate) fn wait_exited(id: &str, limit: Duration) -> String {
    let deadline = std::time::Instant::now() + limit;
    loop {
        let state = run(Command::new("docker").args([
            "inspect",
            "-f",
            "{{.State.Running}} {{.State.ExitCode}}",
            id,
        ]));
        let state = String::from_utf8_lossy(&state.stdout).trim().to_owned();
        if state.starts_with("false") {
            return state;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "container {id} did not finish within {limit:?}"
        );
        std::thread::sleep(Duration::from_secs(1));
    }
}

/// The WAN emulators started by [`Mesh::shape_wan`] (none under tc netem).
pub(crate) struct Shaping {
    pub(crate) children: Vec<std::process::Child>,
    pub(crate) how: String,
}

impl Shaping {
    /// Stops the emulators; returns what they did (their JSON lines).
    pub(crate) fn finish(mut self) -> String {
        let mut reports = Vec::new();
        for mut child in std::mem::take(&mut self.children) {
            let _ = Command::new("kill")
                .args(["-TERM", &child.id().to_string()])
                .status();
            let mut out = String::new();
            if let Some(mut stdout) = child.stdout.take() {
                let _ = std::io::Read::read_to_string(&mut stdout, &mut out);
            }
            let _ = child.wait();
            reports.extend(
                out.lines()
                    .filter(|l| l.contains("received"))
                    .map(str::to_owned),
            );
        }
        if reports.is_empty() {
            "none (tc netem)".into()
        } else {
            reports.join(" ")
        }
    }
}

impl Drop for Shaping {
    fn drop(&mut self) {
        for child in &mut self.children {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// An episode's files in a recordings folder: `{episode}.mcap` and `{episode}.rN.mcap`.
pub(crate) fn episode_files(dir: &Path) -> BTreeMap<String, Vec<PathBuf>> {
    let mut episodes: BTreeMap<String, Vec<PathBuf>> = BTreeMap::new();
    for entry in std::fs::read_dir(dir).expect("recordings") {
        let path = entry.expect("entry").path();
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default()
            .to_owned();
        let Some(stem) = name.strip_suffix(".mcap") else {
            continue;
        };
        let episode = match stem.rsplit_once(".r") {
            Some((base, n)) if n.bytes().all(|b| b.is_ascii_digit()) => base.to_owned(),
            _ => stem.to_owned(),
        };
        episodes.entry(episode).or_default().push(path);
    }
    for files in episodes.values_mut() {
        files.sort();
    }
    episodes
}

pub(crate) fn verify(files: &[PathBuf]) -> mate_recorder::verify::Verification {
    mate_recorder::verify::verify(files).expect("verify")
}

/// What one robot did at one tick, from its recorded `RobotState`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TickStatus {
    pub(crate) status: i32,
    pub(crate) age_nanos: i64,
}

/// Per robot, per tick: status and command age; plus each tick's wall time and the end event.
pub(crate) struct Recorded {
    pub(crate) robots: BTreeMap<u32, BTreeMap<u64, TickStatus>>,
    pub(crate) tick_wall_nanos: BTreeMap<u64, u64>,
    /// Per tick: its slot (authority wall clock), ns.
    pub(crate) tick_slot_nanos: BTreeMap<u64, i64>,
    pub(crate) ended: Option<v1::EpisodeEnded>,
    pub(crate) probe_commands: u64,
    /// Per robot: (target tick, gateway send time with its clock offset applied, the
    /// recorder's receive time, the gateway's clock offset estimate) of every command the
    /// recorder heard (the first copy of each).
    pub(crate) commands: BTreeMap<u32, Vec<(u64, i64, i64, i64)>>,
}

pub(crate) fn read_recording(files: &[PathBuf], probe_device: &str) -> Recorded {
    let mut rec = Recorded {
        robots: BTreeMap::new(),
        tick_wall_nanos: BTreeMap::new(),
        tick_slot_nanos: BTreeMap::new(),
        ended: None,
        probe_commands: 0,
        commands: BTreeMap::new(),
    };
    for file in files {
        let bytes = std::fs::read(file).expect("read recording");
        let stream = mcap::MessageStream::new(&bytes).expect("mcap");
        for message in stream {
            let message = message.expect("message");
            let Some(schema) = message.channel.schema.as_ref().map(|s| s.name.clone()) else {
                continue;
            };
            match schema.as_str() {
                "mate.v1.RobotState" => {
                    let s: v1::RobotState =
                        mate_codec::decode_untagged(&message.data).expect("RobotState");
                    rec.robots.entry(s.robot_index).or_default().insert(
                        s.tick,
                        TickStatus {
                            status: s.command_status,
                            age_nanos: s.command_age_nanos,
                        },
                    );
                }
                "mate.v1.Tick" => {
                    let t: v1::Tick = mate_codec::decode_untagged(&message.data).expect("Tick");
                    rec.tick_wall_nanos.insert(t.seq, t.wall_time_nanos);
                    rec.tick_slot_nanos.insert(t.seq, t.slot_wall_nanos as i64);
                }
                "mate.v1.Event" => {
                    let e: v1::Event = mate_codec::decode_untagged(&message.data).expect("Event");
                    if let Some(v1::event::Kind::EpisodeEnded(ended)) = e.kind {
                        rec.ended = Some(ended);
                    }
                }
                "mate.v1.Command" => {
                    let c: v1::Command =
                        mate_codec::decode_untagged(&message.data).expect("Command");
                    if c.device_id == probe_device {
                        rec.probe_commands += 1;
                    }
                    rec.commands.entry(c.robot_index).or_default().push((
                        c.target_tick,
                        c.sent_wall_nanos as i64 + c.clock_offset_nanos,
                        message.publish_time as i64,
                        c.clock_offset_nanos,
                    ));
                }
                _ => {}
            }
        }
    }
    rec
}

pub(crate) const FRESH: i32 = v1::CommandStatus::Fresh as i32;
pub(crate) const LATE: i32 = v1::CommandStatus::Late as i32;
pub(crate) const SAFE_HOLD: i32 = v1::CommandStatus::SafeHold as i32;

pub(crate) fn percentile(sorted: &[i64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize] as f64 / 1e6
}

/// The single episode recorded in `dir`, checked: verified with 0 ticks missing.
pub(crate) fn the_verified_episode(
    dir: &Path,
) -> (Vec<PathBuf>, mate_recorder::verify::Verification) {
    let episodes = episode_files(dir);
    assert_eq!(episodes.len(), 1, "one episode expected: {episodes:?}");
    let files = episodes.into_values().next().expect("episode");
    let verdict = verify(&files);
    assert!(verdict.ok, "recording does not verify: {verdict:?}");
    assert!(
        verdict.missing_ticks.is_empty(),
        "ticks missing: {:?}",
        verdict.missing_ticks
    );
    (files, verdict)
}
