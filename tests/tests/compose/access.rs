//! Access control: a gateway's (and a renderer's) credentials cannot reach another robot or
//! session.

use super::harness::*;
use std::process::{Command, Output};
use std::time::Duration;

#[derive(serde::Deserialize, Debug)]
struct Probe {
    claim_other: String,
    commands_put: u64,
    own_state_samples: u64,
    other_state_samples: u64,
    other_session_samples: u64,
    other_session_published: u64,
}

fn parse_probe(out: &Output) -> Probe {
    let all = text(out);
    assert!(out.status.success(), "probe: {all}");
    let line = String::from_utf8_lossy(&out.stdout)
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .map(str::to_owned)
        .unwrap_or_else(|| panic!("no probe report: {all}"));
    serde_json::from_str(&line).expect("probe JSON")
}

#[test]
fn access_control_keeps_each_gateway_to_its_own_robot_and_session() {
    let test = "access_control";
    if !docker_ready(test) {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let mesh = Mesh::up("acl");
    let mut args = vec![
        "run", "-d", "console", "episode", "--pace", "realtime", "--ticks", "1000",
    ];
    let client = Mesh::client_args("console");
    args.extend(client.iter().map(String::as_str));
    let console = mesh.compose_ok(&args).trim().to_owned();
    std::thread::sleep(Duration::from_secs(6));
    let probe = |service: &str, identity: &str, extra: &[&str]| {
        let mut args = vec![
            "run".to_owned(),
            "--rm".into(),
            "-T".into(),
            service.into(),
            "probe".into(),
            "--json".into(),
            "--secs".into(),
            "5".into(),
            "--device".into(),
            "probe".into(),
        ];
        args.extend(Mesh::client_args(identity));
        args.extend(extra.iter().map(|s| (*s).to_owned()));
        let compose = repo().join("deploy/compose.yaml");
        let (project, tls) = (mesh.project.clone(), mesh.tls.clone());
        // Each tool container mounts only the key of the identity it runs as.
        let identity_variable = if service == "site-probe" {
            "MATE_PROBE_IDENTITY"
        } else {
            "MATE_CONSOLE_IDENTITY"
        };
        let identity = identity.to_owned();
        std::thread::Builder::new()
            .name(format!("probe-{identity}"))
            .spawn(move || {
                run(Command::new("docker-compose")
                    .arg("-f")
                    .arg(compose)
                    .args(["-p", &project])
                    .args(&args)
                    .env("MATE_TLS_DIR", tls)
                    .env(identity_variable, identity))
            })
            .expect("probe thread")
    };
    // Traffic in another session, from a trusted identity, and a trusted listener that sees it.
    let publisher = probe("console", "console", &["--publish-other-session"]);
    let control = probe("console", "eais-worker", &["--listen-only"]);
    // A gateway's credentials at the site, aimed at robot 1 and the other session.
    let intruder = probe("site-probe", "gateway-alice", &[]);
    // The renderer pool's credentials in the core, aimed at robot 1's command key.
    let renderer = probe("console", "renderer", &[]);
    let (publisher, control, intruder, renderer) = (
        parse_probe(&publisher.join().expect("publisher")),
        parse_probe(&control.join().expect("control")),
        parse_probe(&intruder.join().expect("intruder")),
        parse_probe(&renderer.join().expect("renderer")),
    );
    println!("FIGURES {test}: publisher {publisher:?}");
    println!("FIGURES {test}: trusted listener {control:?}");
    println!("FIGURES {test}: gateway-alice credentials {intruder:?}");
    println!("FIGURES {test}: renderer credentials {renderer:?}");
    // Wait for the episode.
    let state = wait_exited(&console, Duration::from_secs(90));
    assert!(state.ends_with(" 0"), "episode failed: {}", mesh.logs());
    let dir = mesh.recordings();
    let (files, _) = the_verified_episode(&dir);
    let rec = read_recording(&files, "probe");
    let ended = rec.ended.expect("EpisodeEnded");
    let robot1 = &ended.command_stats[1];
    println!(
        "FIGURES {test}: robot 1 at the authority: {} applied, {} rejected; probe commands in the recording: {}",
        robot1.applied, robot1.rejected, rec.probe_commands
    );

    // The probes worked: traffic existed and each was connected.
    assert!(publisher.other_session_published > 100);
    assert!(
        control.other_session_samples > 0,
        "the trusted listener must see the other session (else the test proves nothing)"
    );
    assert!(intruder.own_state_samples > 0, "intruder not connected");
    assert!(intruder.commands_put > 100 && renderer.commands_put > 100);
    // Refused by the router: no reply to the claim, nothing of robot 1 or the other session.
    assert!(
        intruder.claim_other.starts_with("no reply"),
        "the site router must drop the claim of robot 1: {}",
        intruder.claim_other
    );
    assert!(
        renderer.claim_other.starts_with("no reply"),
        "the core router must drop a renderer's claim: {}",
        renderer.claim_other
    );
    assert_eq!(intruder.other_state_samples, 0);
    assert_eq!(intruder.other_session_samples, 0);
    assert_eq!(renderer.other_session_samples, 0);
    // 0 effect on the world: no probe command reached the authority (it would count them as
    // rejected: wrong device) nor the recorder.
    assert_eq!(robot1.rejected, 0, "a probe command reached the authority");
    assert_eq!(
        rec.probe_commands, 0,
        "a probe command reached the recorder"
    );
    assert!(robot1.applied > 500, "bob's own commands still apply");
}
