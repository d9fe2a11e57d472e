//! The Kubernetes manifests (`deploy/k8s/`) against what they name: the images
//! `deploy/docker/build-images.sh` builds and their entrypoints (`deploy/docker/Dockerfile`), the
//! flags each `mate` subcommand takes (its own `--help`), the secrets `deploy/k8s/secrets.sh`
//! makes from `mate acl`'s output, the health port each service is told to serve; and one
//! service process answering its probes.

use super::{generated_zenoh_configs, identity_of, tls_configs_named, yaml_docs};
use mate_deploy_policy::Assignment;
use mate_tests::repo_root;
use serde_yaml::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

/// Every document of every `deploy/k8s/*.yaml`, with its file name, files in name order.
fn manifests() -> Vec<(String, Value)> {
    let dir = repo_root().join("deploy/k8s");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("deploy/k8s")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .collect();
    paths.sort();
    let mut docs = Vec::new();
    for path in paths {
        let file = path.file_name().and_then(|n| n.to_str()).expect("name");
        for doc in yaml_docs(&path) {
            docs.push((file.to_owned(), doc));
        }
    }
    docs
}

/// The workloads (Deployments and StatefulSets): (name, document).
fn workloads() -> Vec<(String, Value)> {
    manifests()
        .into_iter()
        .filter(|(_, doc)| matches!(doc["kind"].as_str(), Some("Deployment" | "StatefulSet")))
        .map(|(_, doc)| {
            (
                doc["metadata"]["name"].as_str().expect("name").to_owned(),
                doc,
            )
        })
        .collect()
}

fn containers(workload: &Value) -> &[Value] {
    workload["spec"]["template"]["spec"]["containers"]
        .as_sequence()
        .expect("containers")
}

fn strings(value: &Value) -> Vec<&str> {
    value
        .as_sequence()
        .map(|items| items.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default()
}

/// The value after `flag` in `args`.
fn flag<'a>(args: &[&'a str], flag: &str) -> Option<&'a str> {
    let at = args.iter().position(|a| *a == flag)?;
    args.get(at + 1).copied()
}

/// The images `build-images.sh --release` builds, each with the Dockerfile target it is built
/// from, read from the script: its `for service in …` list and its `-t` names, the tag from its
/// `--release)` case.
fn release_images() -> BTreeMap<String, String> {
    let script = std::fs::read_to_string(repo_root().join("deploy/docker/build-images.sh"))
        .expect("build-images.sh");
    let profile = script
        .lines()
        .find_map(|l| l.trim().strip_prefix("--release) profile="))
        .and_then(|rest| rest.split_whitespace().next())
        .expect("the --release case sets the profile");
    assert!(
        script.contains("tag=\"${MATE_TAG:-$profile}\""),
        "the tag is no longer the profile's name: update this parser"
    );
    let services: Vec<&str> = script
        .lines()
        .find_map(|l| l.trim().strip_prefix("for service in "))
        .and_then(|rest| rest.split(';').next())
        .expect("the per-service loop")
        .split_whitespace()
        .collect();
    let mut images = BTreeMap::new();
    for line in script.lines().filter(|l| l.contains("docker build")) {
        let words: Vec<&str> = line.split_whitespace().collect();
        let (Some(name), Some(target)) = (flag(&words, "-t"), flag(&words, "--target")) else {
            continue;
        };
        let (name, target) = (name.trim_matches('"'), target.trim_matches('"'));
        let each: Vec<&str> = if name.contains("$service") {
            services.clone()
        } else {
            vec![""]
        };
        for service in each {
            let image = name.replace("$service", service).replace("$tag", profile);
            images.insert(image, target.replace("$service", service));
        }
    }
    assert!(images.len() >= 7, "{images:?}");
    images
}

/// Each Dockerfile target's ENTRYPOINT.
fn entrypoints() -> BTreeMap<String, Vec<String>> {
    let text =
        std::fs::read_to_string(repo_root().join("deploy/docker/Dockerfile")).expect("Dockerfile");
    let mut entrypoints = BTreeMap::new();
    let mut target = None;
    for line in text.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        if words.first() == Some(&"FROM") {
            target = words
                .iter()
                .position(|w| w.eq_ignore_ascii_case("AS"))
                .map(|at| words[at + 1].to_owned());
        } else if let (Some(json), Some(t)) = (line.strip_prefix("ENTRYPOINT "), &target) {
            let argv: Vec<String> = serde_json::from_str(json).expect("ENTRYPOINT in exec form");
            entrypoints.insert(t.clone(), argv);
        }
    }
    entrypoints
}

/// The `mate` binary of this build (target/debug/mate beside the test's own folder), or
/// `MATE_BIN`. `cargo test --workspace` builds it; `cargo test -p mate-tests` alone does not.
fn mate_bin() -> PathBuf {
    if let Some(path) = std::env::var_os("MATE_BIN") {
        return PathBuf::from(path);
    }
    let exe = std::env::current_exe().expect("test executable");
    let bin = exe
        .parent()
        .and_then(std::path::Path::parent)
        .expect("target dir")
        .join("mate");
    assert!(
        bin.is_file(),
        "{} is missing: `cargo build -p mate` first (or set MATE_BIN)",
        bin.display()
    );
    bin
}

/// The long flags `mate <subcommand> --help` defines: the option lines' own names, not flags
/// their descriptions mention.
fn flags_of(subcommand: &str) -> BTreeSet<String> {
    let out = std::process::Command::new(mate_bin())
        .args([subcommand, "--help"])
        .output()
        .expect("run mate");
    assert!(out.status.success(), "mate {subcommand} --help failed");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let mut flags = BTreeSet::new();
    for line in text
        .lines()
        .map(str::trim_start)
        .filter(|l| l.starts_with('-'))
    {
        for word in line.split_whitespace().take_while(|w| w.starts_with('-')) {
            if let Some(name) = word.trim_end_matches(',').strip_prefix("--") {
                flags.insert(format!(
                    "--{}",
                    name.split(['=', '[']).next().unwrap_or(name)
                ));
            }
        }
    }
    flags
}

/// CPU in millicores or memory in bytes, from a Kubernetes quantity (`500m`, `2`, `256Mi`).
fn quantity(text: &str) -> u64 {
    let (number, scale) = [
        ("Gi", 1u64 << 30),
        ("Mi", 1 << 20),
        ("Ki", 1 << 10),
        ("m", 1),
    ]
    .into_iter()
    .find_map(|(suffix, scale)| text.strip_suffix(suffix).map(|n| (n, scale)))
    .unwrap_or((text, 1000));
    number.parse::<u64>().expect("a whole quantity") * scale
}

/// The container port a probe's `port` (a number or a port's name) means.
fn probe_port(container: &Value, port: &Value) -> u64 {
    if let Some(number) = port.as_u64() {
        return number;
    }
    let name = port.as_str().expect("a port number or name");
    container["ports"]
        .as_sequence()
        .into_iter()
        .flatten()
        .find(|p| p["name"].as_str() == Some(name))
        .and_then(|p| p["containerPort"].as_u64())
        .unwrap_or_else(|| panic!("no container port named {name}"))
}

#[test]
fn every_kubernetes_manifest_parses_and_references_what_exists() {
    let generated = generated_zenoh_configs();
    let mut kinds = Vec::new();
    let mut workloads = Vec::new();
    let mut headless = Vec::new();
    for (file, doc) in manifests() {
        let kind = doc["kind"]
            .as_str()
            .unwrap_or_else(|| panic!("{file}: no kind"));
        assert!(
            doc["apiVersion"].as_str().is_some(),
            "{file}: no apiVersion"
        );
        let name = doc["metadata"]["name"].as_str().expect("metadata.name");
        let mut named = Vec::new();
        tls_configs_named(&doc, &mut named);
        for config in named {
            assert!(
                generated.contains(&config),
                "{file}: /tls/{config} is not generated"
            );
        }
        if matches!(kind, "Deployment" | "StatefulSet") {
            let selector = &doc["spec"]["selector"]["matchLabels"];
            let labels = &doc["spec"]["template"]["metadata"]["labels"];
            for (k, v) in selector.as_mapping().expect("selector") {
                assert_eq!(
                    &labels[k], v,
                    "{name}: the selector must match the pod labels"
                );
            }
            workloads.push((name.to_owned(), doc.clone()));
        }
        if kind == "Service" && doc["spec"]["clusterIP"].as_str() == Some("None") {
            headless.push((name.to_owned(), doc["spec"]["selector"].clone()));
        }
        if kind == "HorizontalPodAutoscaler" {
            let target = doc["spec"]["scaleTargetRef"]["name"]
                .as_str()
                .expect("target");
            kinds.push(format!("hpa->{target}"));
        }
        kinds.push(format!("{kind}/{name}"));
    }
    for needed in [
        "Deployment/router-core",
        "Service/router-core",
        "Deployment/authority",
        "Deployment/renderer",
        "HorizontalPodAutoscaler/renderer",
        "StatefulSet/recorder",
        "Service/recorder",
    ] {
        assert!(
            kinds.iter().any(|k| k == needed),
            "deploy/k8s lacks {needed}: {kinds:?}"
        );
    }
    for k in kinds.iter().filter_map(|k| k.strip_prefix("hpa->")) {
        assert!(
            workloads
                .iter()
                .any(|(d, doc)| d == k && doc["kind"] == "Deployment"),
            "the autoscaler targets a missing Deployment {k}"
        );
    }
    // A StatefulSet's governing Service exists, is headless, and selects its pods.
    for (name, doc) in workloads.iter().filter(|(_, d)| d["kind"] == "StatefulSet") {
        let service = doc["spec"]["serviceName"].as_str().expect("serviceName");
        let (_, selector) = headless
            .iter()
            .find(|(n, _)| n == service)
            .unwrap_or_else(|| panic!("{name}: no headless Service {service}"));
        let labels = &doc["spec"]["template"]["metadata"]["labels"];
        for (k, v) in selector.as_mapping().expect("selector") {
            assert_eq!(&labels[k], v, "Service {service} must select {name}'s pods");
        }
    }
}

/// `secrets.sh`'s `identity → Zenoh config` table.
fn secrets_made() -> BTreeMap<String, String> {
    let script =
        std::fs::read_to_string(repo_root().join("deploy/k8s/secrets.sh")).expect("secrets.sh");
    let table = script
        .split_once("declare -A config=(")
        .and_then(|(_, rest)| rest.split_once(')'))
        .map(|(table, _)| table)
        .expect("the config table");
    table
        .lines()
        .filter_map(|l| l.trim().strip_prefix('['))
        .map(|l| {
            let (id, config) = l.split_once("]=").expect("[id]=config");
            (id.to_owned(), config.to_owned())
        })
        .collect()
}

/// Each container mounts, read-only with mode 0400, exactly one secret at /tls: its own
/// identity's (the one whose config `--zenoh-config` names), one `secrets.sh` makes, and of it
/// only the CA certificate, its key and certificate and its config; images are release ones.
#[test]
fn every_pod_mounts_only_its_own_secret_and_runs_a_release_image() {
    let made = secrets_made();
    let generated = generated_zenoh_configs();
    let assignment =
        Assignment::load(&repo_root().join("deploy/config/assignment.toml")).expect("assignment");
    let identities: Vec<&String> = assignment
        .services
        .iter()
        .chain([&assignment.renderer, &assignment.core_router.cn])
        .collect();
    let mut seen = Vec::new();
    for (name, workload) in workloads() {
        let pod = &workload["spec"]["template"]["spec"];
        let volumes = pod["volumes"].as_sequence().expect("volumes");
        for container in containers(&workload) {
            let who = format!("{name}/{}", container["name"].as_str().expect("name"));
            let image = container["image"].as_str().expect("image");
            assert!(
                image.ends_with(":release"),
                "{who} runs {image}: pods run the release build (build-images.sh --release)"
            );
            let args = strings(&container["args"]);
            let config = flag(&args, "--zenoh-config")
                .and_then(|c| c.strip_prefix("/tls/"))
                .unwrap_or_else(|| panic!("{who}: --zenoh-config /tls/…"));
            let id = identity_of(config);
            assert!(
                identities.iter().any(|i| *i == id),
                "{who}: {id} is no identity"
            );
            assert_eq!(
                made.get(id).map(String::as_str),
                Some(config),
                "{who}: secrets.sh"
            );
            assert!(generated.contains(&config.to_owned()), "{who}: {config}");
            let mounts = container["volumeMounts"].as_sequence().expect("mounts");
            let secret_mounts: Vec<&Value> = mounts
                .iter()
                .filter(|m| {
                    volumes
                        .iter()
                        .any(|v| v["name"] == m["name"] && !v["secret"].is_null())
                })
                .collect();
            assert_eq!(secret_mounts.len(), 1, "{who}: one secret, its own");
            let mount = secret_mounts[0];
            assert_eq!(mount["mountPath"].as_str(), Some("/tls"), "{who}");
            assert_eq!(mount["readOnly"].as_bool(), Some(true), "{who}");
            let volume = volumes
                .iter()
                .find(|v| v["name"] == mount["name"])
                .expect("the mounted volume");
            let secret = &volume["secret"];
            assert_eq!(
                secret["secretName"].as_str(),
                Some(&*format!("mate-tls-{id}")),
                "{who}"
            );
            assert_eq!(secret["defaultMode"].as_u64(), Some(0o400), "{who}");
            let mut items: Vec<(&str, &str)> = secret["items"]
                .as_sequence()
                .unwrap_or_else(|| panic!("{who}: the secret's files are listed"))
                .iter()
                .map(|i| {
                    (
                        i["key"].as_str().expect("key"),
                        i["path"].as_str().expect("path"),
                    )
                })
                .collect();
            items.sort();
            // The files secrets.sh puts in the secret, under their own names.
            let mut expected = [
                "ca.crt".to_owned(),
                format!("{id}.crt"),
                format!("{id}.key"),
                config.to_owned(),
            ];
            expected.sort();
            let expected: Vec<(&str, &str)> =
                expected.iter().map(|f| (f.as_str(), f.as_str())).collect();
            assert_eq!(items, expected, "{who}");
            seen.push(format!("{who}={id}"));
        }
        // Every pod volume is a secret, and one container's: none reads another's key.
        for volume in volumes {
            assert!(!volume["secret"].is_null(), "{name}: {:?}", volume["name"]);
            let mounted = containers(&workload)
                .iter()
                .filter(|c| {
                    c["volumeMounts"]
                        .as_sequence()
                        .is_some_and(|m| m.iter().any(|m| m["name"] == volume["name"]))
                })
                .count();
            assert_eq!(mounted, 1, "{name}: {:?}", volume["name"]);
        }
    }
    assert_eq!(
        seen,
        [
            "authority/authority=authority",
            "recorder/recorder=recorder",
            "recorder/eais-worker=eais-worker",
            "renderer/renderer=renderer",
            "router-core/router=router-core",
        ]
    );
    // secrets.sh makes no secret that no pod mounts.
    let used: BTreeSet<&str> = seen.iter().filter_map(|s| s.split('=').nth(1)).collect();
    let made: BTreeSet<&str> = made.keys().map(String::as_str).collect();
    assert_eq!(used, made, "secrets.sh against the pods");
    // And its file list is the one checked above.
    let script =
        std::fs::read_to_string(repo_root().join("deploy/k8s/secrets.sh")).expect("secrets.sh");
    assert!(script.contains(r#"files=(ca.crt "$id.crt" "$id.key" "${config[$id]}")"#));
}

/// Every container runs an image `build-images.sh --release` builds, and every flag it is
/// given (after its image's entrypoint) is one its `mate` subcommand lists in `--help`.
#[test]
fn every_container_runs_a_built_image_with_flags_its_subcommand_takes() {
    let images = release_images();
    let entrypoints = entrypoints();
    let mut help: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut checked = 0;
    for (name, workload) in workloads() {
        for container in containers(&workload) {
            let image = container["image"].as_str().expect("image");
            let target = images
                .get(image)
                .unwrap_or_else(|| panic!("{name}: {image} is not built by build-images.sh"));
            let entrypoint = &entrypoints[target];
            assert_eq!(entrypoint[0], "mate", "{image}");
            let subcommand = entrypoint
                .get(1)
                .expect("a service image names its service");
            let flags = help
                .entry(subcommand.clone())
                .or_insert_with(|| flags_of(subcommand));
            assert!(
                flags.contains("--help") && flags.len() > 3,
                "{subcommand}: {flags:?}"
            );
            let argv: Vec<&str> = entrypoint[2..]
                .iter()
                .map(String::as_str)
                .chain(strings(&container["args"]))
                .collect();
            for arg in argv.iter().filter(|a| a.starts_with("--")) {
                let arg = arg.split('=').next().unwrap_or(arg);
                assert!(
                    flags.contains(arg),
                    "{name}: `mate {subcommand}` takes no {arg} (it takes {flags:?})"
                );
                checked += 1;
            }
        }
    }
    assert!(checked >= 15, "{checked}");
}

/// Every container asks for CPU and memory and is bounded in both; every service container
/// has liveness (`/livez`) and readiness (`/readyz`) probes on the port it is told to serve
/// them on (`--health-listen`); the router's probes reach the port its config listens on.
#[test]
fn every_container_has_requests_limits_and_probes_on_its_health_port() {
    let assignment =
        Assignment::load(&repo_root().join("deploy/config/assignment.toml")).expect("assignment");
    let router_port: u64 = assignment
        .core_router
        .listen
        .rsplit(':')
        .next()
        .and_then(|p| p.parse().ok())
        .expect("the core router's listen port");
    let mut probed = Vec::new();
    for (name, workload) in workloads() {
        let mut health_ports = BTreeSet::new();
        for container in containers(&workload) {
            let who = format!("{name}/{}", container["name"].as_str().expect("name"));
            let resources = &container["resources"];
            for what in ["cpu", "memory"] {
                let request = resources["requests"][what].as_str();
                let limit = resources["limits"][what].as_str();
                let (Some(request), Some(limit)) = (request, limit) else {
                    panic!("{who}: requests and limits of {what}");
                };
                assert!(quantity(request) <= quantity(limit), "{who}: {what}");
            }
            let args = strings(&container["args"]);
            let probes = [("livenessProbe", "/livez"), ("readinessProbe", "/readyz")];
            match flag(&args, "--health-listen") {
                Some(listen) => {
                    let port: u64 = listen
                        .rsplit(':')
                        .next()
                        .and_then(|p| p.parse().ok())
                        .unwrap_or_else(|| panic!("{who}: --health-listen {listen}"));
                    assert!(
                        health_ports.insert(port),
                        "{who}: port {port} taken in its pod"
                    );
                    for (probe, path) in probes {
                        let get = &container[probe]["httpGet"];
                        assert_eq!(get["path"].as_str(), Some(path), "{who}: {probe}");
                        assert_eq!(probe_port(container, &get["port"]), port, "{who}: {probe}");
                    }
                    probed.push(format!("{who}:{port}"));
                }
                None => {
                    // Only the router serves no health endpoint of its own.
                    assert!(
                        container["image"]
                            .as_str()
                            .is_some_and(|i| i.starts_with("mate-router:")),
                        "{who}"
                    );
                    for (probe, _) in probes {
                        let port = probe_port(container, &container[probe]["tcpSocket"]["port"]);
                        assert_eq!(port, router_port, "{who}: {probe}");
                    }
                    probed.push(format!("{who}:tcp{router_port}"));
                }
            }
        }
    }
    assert_eq!(
        probed,
        [
            "authority/authority:8081",
            "recorder/recorder:8081",
            "recorder/eais-worker:8082",
            "renderer/renderer:8081",
            "router-core/router:tcp7447",
        ]
    );
}

/// The episodes volume is the StatefulSet's own claim (ReadWriteOnce, so one pod), mounted by
/// both its containers at the folder the recorder's image writes to: the EAIS worker reads the
/// closed files by the paths the recorder announces.
#[test]
fn the_recorder_pod_shares_its_claimed_episodes_volume_between_recorder_and_eais_worker() {
    let (_, recorder) = workloads()
        .into_iter()
        .find(|(name, doc)| name == "recorder" && doc["kind"] == "StatefulSet")
        .expect("the recorder StatefulSet");
    assert_eq!(
        recorder["spec"]["replicas"].as_u64(),
        Some(1),
        "one recorder per session"
    );
    let claims = recorder["spec"]["volumeClaimTemplates"]
        .as_sequence()
        .expect("volumeClaimTemplates");
    assert_eq!(claims.len(), 1);
    let claim = &claims[0];
    let volume = claim["metadata"]["name"].as_str().expect("claim name");
    assert_eq!(strings(&claim["spec"]["accessModes"]), ["ReadWriteOnce"]);
    assert!(
        claim["spec"]["resources"]["requests"]["storage"]
            .as_str()
            .is_some()
    );
    // The recorder image writes where its entrypoint's --out says.
    let entrypoint = &entrypoints()[&release_images()["mate-recorder:release"]];
    let at = entrypoint.iter().position(|a| a == "--out").expect("--out");
    let out = &entrypoint[at + 1];
    let mut mounted_by = Vec::new();
    for container in containers(&recorder) {
        let name = container["name"].as_str().expect("name");
        let mount = container["volumeMounts"]
            .as_sequence()
            .expect("mounts")
            .iter()
            .find(|m| m["name"].as_str() == Some(volume))
            .unwrap_or_else(|| panic!("{name} does not mount {volume}"));
        assert_eq!(mount["mountPath"].as_str(), Some(out.as_str()), "{name}");
        assert_ne!(
            mount["readOnly"].as_bool(),
            Some(true),
            "{name} writes there"
        );
        mounted_by.push(container["image"].as_str().expect("image"));
    }
    assert_eq!(
        mounted_by,
        ["mate-recorder:release", "mate-eais-worker:release"]
    );
}

/// A recorder process started with `--health-listen 127.0.0.1:0` logs the port it took, is
/// alive, turns ready once subscribed with a writable folder, and refuses other paths.
#[test]
fn a_recorder_process_serves_its_probes_on_the_port_it_logs() {
    use std::io::{BufRead, Read, Write};
    let dir = mate_tests::temp_dir("health-recorder");
    let mut child = std::process::Command::new(mate_bin())
        .args([
            "recorder",
            "--session",
            "health-e2e",
            "--health-listen",
            "127.0.0.1:0",
            "--out",
        ])
        .arg(&dir)
        .env("MATE_LOG", "info")
        .env("NO_COLOR", "1")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn mate recorder");
    struct Kill(std::process::Child);
    impl Drop for Kill {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let stderr = child.stderr.take().expect("stderr");
    let mut child = Kill(child);
    let (tx, rx) = std::sync::mpsc::sync_channel::<String>(1024);
    std::thread::Builder::new()
        .name("recorder-log".into())
        .spawn(move || {
            for line in std::io::BufReader::new(stderr)
                .lines()
                .map_while(Result::ok)
            {
                if tx.try_send(line).is_err() {
                    break;
                }
            }
        })
        .expect("log reader");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let addr = loop {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        let line = rx
            .recv_timeout(left)
            .expect("the health endpoint's log line in time");
        if let Some((_, rest)) = line.split_once("health endpoint on http://") {
            break rest.split_whitespace().next().expect("address").to_owned();
        }
    };
    let get = |path: &str| -> (u16, String) {
        let mut stream = std::net::TcpStream::connect(&addr).expect("connect");
        stream
            .set_read_timeout(Some(std::time::Duration::from_secs(10)))
            .expect("timeout");
        write!(stream, "GET {path} HTTP/1.1\r\nHost: probe\r\n\r\n").expect("write");
        let mut answer = String::new();
        stream.read_to_string(&mut answer).expect("read");
        let status = answer.get(9..12).and_then(|s| s.parse().ok()).unwrap_or(0);
        (
            status,
            answer
                .split_once("\r\n\r\n")
                .map_or("", |(_, b)| b)
                .to_owned(),
        )
    };
    let (status, body) = loop {
        let (status, body) = get("/readyz");
        if status == 200 || std::time::Instant::now() > deadline {
            break (status, body);
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    };
    assert_eq!(status, 200, "{body}");
    assert!(
        body.contains(r#""service":"recorder","state":"ready""#),
        "{body}"
    );
    let (status, body) = get("/livez");
    assert_eq!(status, 200, "{body}");
    assert!(body.contains(r#""state":"live""#), "{body}");
    assert_eq!(get("/metrics").0, 404);
    assert!(
        child.0.try_wait().expect("wait").is_none(),
        "the recorder is still up"
    );
    let _ = std::fs::remove_dir_all(dir);
}
