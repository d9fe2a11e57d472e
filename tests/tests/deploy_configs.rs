//! Every deploy file is loaded by a test: Zenoh JSON5 configs by Zenoh itself, service configs
//! by the loader `mate <service> --config` uses into their typed (deny_unknown_fields) configs,
//! the Compose file and the Kubernetes manifests ([`kubernetes`]) as YAML checked against what
//! they must reference.

use mate_deploy_policy::Assignment;
use mate_tests::repo_root;
use std::path::{Path, PathBuf};

/// The Kubernetes manifests: images, flags, secrets, probes, the recorder's volume.
#[path = "deploy_configs/kubernetes.rs"]
mod kubernetes;

#[test]
fn every_zenoh_config_parses() {
    let dir = repo_root().join("deploy/zenoh");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).expect("deploy/zenoh") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "json5") {
            zenoh::Config::from_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            n += 1;
        }
    }
    assert!(
        n >= 2,
        "expected the router and client configs in {}",
        dir.display()
    );
}

/// Parses `path` as the config type its file name names; the error with its whole chain.
type Parser = fn(&Path) -> Result<(), String>;

/// Which type each `deploy/config/{name}.toml` (or `{name}-{variant}.toml`) parses into, each
/// refusing unknown keys: the service configs through the loader every `mate <service>
/// --config` uses, the assignment through `mate acl`'s own loader (which also checks it).
fn parsers() -> [(&'static str, &'static str, Parser); 6] {
    [
        (
            "authority",
            "mate_authority::AuthorityConfig",
            service::<mate_authority::AuthorityConfig>,
        ),
        (
            "gateway",
            "mate_gateway::GatewayConfig",
            service::<mate_gateway::GatewayConfig>,
        ),
        (
            "recorder",
            "mate_recorder::RecorderConfig",
            service::<mate_recorder::RecorderConfig>,
        ),
        (
            "renderer",
            "mate_renderer::RendererConfig",
            service::<mate_renderer::RendererConfig>,
        ),
        (
            "eais-worker",
            "mate_eais_worker::EaisWorkerConfig",
            service::<mate_eais_worker::EaisWorkerConfig>,
        ),
        ("assignment", "mate_deploy_policy::Assignment", assignment),
    ]
}

fn assignment(path: &Path) -> Result<(), String> {
    Assignment::load(path).map(drop).map_err(|e| chain(&e))
}

fn service<T: serde::de::DeserializeOwned>(path: &Path) -> Result<(), String> {
    mate_mesh::load_toml::<T>(path)
        .map(drop)
        .map_err(|e| chain(&e))
}

/// An error and its causes, as one line.
fn chain(error: &dyn std::error::Error) -> String {
    let mut text = error.to_string();
    let mut cause = error.source();
    while let Some(c) = cause {
        text.push_str(": ");
        text.push_str(&c.to_string());
        cause = c.source();
    }
    text
}

/// The type `path` parses into, by its file name.
fn parser_of(path: &Path) -> (&'static str, Parser) {
    let stem = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or_default();
    parsers()
        .into_iter()
        .find(|(name, _, _)| stem == *name || stem.starts_with(&format!("{name}-")))
        .map(|(_, type_name, parse)| (type_name, parse))
        .unwrap_or_else(|| panic!("no config type registered for {}", path.display()))
}

fn shipped_service_configs() -> Vec<PathBuf> {
    let dir = repo_root().join("deploy/config");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("deploy/config")
        .map(|entry| entry.expect("entry").path())
        .filter(|path| path.extension().is_some_and(|e| e == "toml"))
        .collect();
    paths.sort();
    paths
}

#[test]
fn every_service_config_parses_into_its_services_config_type() {
    let mut parsed = Vec::new();
    for path in shipped_service_configs() {
        let (type_name, parse) = parser_of(&path);
        parse(&path).unwrap_or_else(|e| panic!("{} as {type_name}: {e}", path.display()));
        let name = path.file_name().and_then(|n| n.to_str()).expect("name");
        parsed.push(format!("{name} as {type_name}"));
    }
    assert_eq!(
        parsed,
        [
            "assignment.toml as mate_deploy_policy::Assignment",
            "authority.toml as mate_authority::AuthorityConfig",
            "renderer-compose.toml as mate_renderer::RendererConfig",
            "renderer.toml as mate_renderer::RendererConfig",
        ],
        "a new deploy/config file: add it here"
    );
}

/// A key the service would not read, at the top of each shipped file and at the top of each of
/// its tables (`[mesh]`, `[stereo]`, `[[gateway]]`), is refused, and the error names the file
/// and the key.
#[test]
fn an_unknown_key_in_any_table_of_a_shipped_config_is_refused_by_name() {
    let dir = mate_tests::temp_dir("unknown-keys");
    let mut refused = 0;
    for path in shipped_service_configs() {
        let (type_name, parse) = parser_of(&path);
        let text = std::fs::read_to_string(&path).expect("read");
        let lines: Vec<&str> = text.lines().collect();
        // Before the first line, and after every table header.
        let places = std::iter::once(0).chain(
            lines
                .iter()
                .enumerate()
                .filter(|(_, line)| line.starts_with('['))
                .map(|(i, _)| i + 1),
        );
        for at in places {
            let mut edited = lines.clone();
            edited.insert(at, "unexpected_key = 1");
            let copy = dir.join(path.file_name().expect("name"));
            std::fs::write(&copy, edited.join("\n")).expect("write");
            let Err(error) = parse(&copy) else {
                panic!(
                    "{} as {type_name} took an unknown key at line {}",
                    path.display(),
                    at + 1
                );
            };
            assert!(
                error.contains(&copy.display().to_string())
                    && error.contains("unknown field `unexpected_key`"),
                "{}: unclear error: {error}",
                path.display()
            );
            refused += 1;
        }
    }
    // The top of every file, authority's [mesh], renderer's [stereo] and [mesh], assignment's
    // two [[gateway]] entries.
    assert_eq!(refused, 4 + 1 + 2 + 2);
    let _ = std::fs::remove_dir_all(dir);
}

fn yaml_docs(path: &std::path::Path) -> Vec<serde_yaml::Value> {
    use serde::Deserialize;
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_yaml::Deserializer::from_str(&text)
        .map(|doc| {
            serde_yaml::Value::deserialize(doc)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        })
        .filter(|doc| !doc.is_null())
        .collect()
}

/// Every `/tls/….json5` a deploy file names.
fn tls_configs_named(doc: &serde_yaml::Value, found: &mut Vec<String>) {
    match doc {
        serde_yaml::Value::String(s) => {
            if let Some(name) = s.strip_prefix("/tls/")
                && name.ends_with(".json5")
            {
                found.push(name.to_owned());
            }
        }
        serde_yaml::Value::Sequence(items) => {
            items.iter().for_each(|i| tls_configs_named(i, found))
        }
        serde_yaml::Value::Mapping(map) => map.values().for_each(|v| tls_configs_named(v, found)),
        serde_yaml::Value::Tagged(t) => tls_configs_named(&t.value, found),
        _ => {}
    }
}

/// The Zenoh configs `mate acl` generates from the deployment's assignment, each parsed by Zenoh.
fn generated_zenoh_configs() -> Vec<String> {
    let assignment =
        Assignment::load(&repo_root().join("deploy/config/assignment.toml")).expect("assignment");
    let dir = mate_tests::temp_dir("acl");
    let names: Vec<String> = mate_deploy_policy::write(&assignment, "/tls", &dir)
        .expect("generate")
        .into_iter()
        .map(|path| {
            zenoh::Config::from_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            path.file_name()
                .and_then(|n| n.to_str())
                .expect("name")
                .to_owned()
        })
        .collect();
    let _ = std::fs::remove_dir_all(dir);
    names
}

#[test]
fn the_compose_file_runs_the_whole_mesh_on_generated_configs() {
    let docs = yaml_docs(&repo_root().join("deploy/compose.yaml"));
    assert_eq!(docs.len(), 1);
    let services = docs[0]["services"].as_mapping().expect("services");
    let names: Vec<&str> = services.keys().filter_map(|k| k.as_str()).collect();
    for needed in [
        "router-core",
        "router-site",
        "authority",
        "recorder",
        "renderer-0",
        "renderer-1",
        "eais-worker",
        "gateway-alice",
        "gateway-bob",
        "console",
    ] {
        assert!(names.contains(&needed), "compose.yaml lacks {needed}");
    }
    // The gateways are at the site only, behind its router; nothing else is.
    for (name, service) in services {
        let name = name.as_str().expect("name");
        let networks: Vec<&str> = service["networks"]
            .as_sequence()
            .unwrap_or_else(|| panic!("{name} names its networks"))
            .iter()
            .filter_map(|n| n.as_str())
            .collect();
        let at_site = networks.contains(&"site");
        let expected_at_site =
            name.starts_with("gateway-") || name == "router-site" || name == "site-probe";
        assert_eq!(at_site, expected_at_site, "{name} on {networks:?}");
    }
    assert!(
        docs[0]["volumes"]["recordings"].is_null() || docs[0]["volumes"]["recordings"].is_mapping()
    );
    let mut named = Vec::new();
    tls_configs_named(&docs[0], &mut named);
    let generated = generated_zenoh_configs();
    assert!(named.len() >= 9, "{named:?}");
    for name in named {
        assert!(
            generated.contains(&name),
            "compose.yaml uses /tls/{name}, which `mate acl` does not make"
        );
    }
}

/// `${NAME:-default}` → `default`, as Compose reads it with `NAME` unset.
fn compose_defaults(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(start) = rest.find("${") {
        out.push_str(&rest[..start]);
        let end = rest[start..].find('}').expect("a closing brace") + start;
        let inner = &rest[start + 2..end];
        out.push_str(inner.split_once(":-").map_or("", |(_, default)| default));
        rest = &rest[end + 1..];
    }
    out.push_str(rest);
    out
}

/// The identity whose Zenoh config is `config` (`client-{cn}.json5`, or `{router}.json5`).
fn identity_of(config: &str) -> &str {
    let stem = config.strip_suffix(".json5").expect("a .json5 config");
    stem.strip_prefix("client-").unwrap_or(stem)
}

/// What each container may read of the TLS material: the CA certificate, its own identity's
/// certificate and key, its own config, each file mounted read-only on its own; never the whole
/// folder, never another identity's key, never the CA's key.
#[test]
fn every_container_mounts_only_its_own_key_and_the_ca_certificate() {
    let docs = yaml_docs(&repo_root().join("deploy/compose.yaml"));
    let services = docs[0]["services"].as_mapping().expect("services");
    let mut checked = Vec::new();
    for (name, service) in services {
        let name = name.as_str().expect("name");
        let mut tls = Vec::new();
        for volume in service["volumes"].as_sequence().into_iter().flatten() {
            let spec = compose_defaults(volume.as_str().expect("short volume syntax"));
            let parts: Vec<&str> = spec.split(':').collect();
            let (source, target) = (parts[0], parts.get(1).copied().unwrap_or_default());
            assert!(
                !source.trim_end_matches('/').ends_with("tls/out") && target != "/tls",
                "{name} mounts the whole TLS folder: {spec}"
            );
            let Some(file) = target.strip_prefix("/tls/") else {
                assert!(!source.contains("tls/out"), "{name}: {spec}");
                continue;
            };
            assert_eq!(parts.len(), 3, "{name}: {spec}");
            assert_eq!(parts[2], "ro", "{name} mounts {file} writable");
            assert_eq!(
                source,
                format!("./tls/out/{file}"),
                "{name}: {file} comes from the generated folder under its own name"
            );
            tls.push(file.to_owned());
        }
        let config = tls
            .iter()
            .find(|f| f.ends_with(".json5"))
            .unwrap_or_else(|| panic!("{name} mounts no Zenoh config"))
            .clone();
        let id = identity_of(&config);
        let mut expected = vec![
            "ca.crt".to_owned(),
            format!("{id}.crt"),
            format!("{id}.key"),
            config.clone(),
        ];
        expected.sort();
        tls.sort();
        assert_eq!(
            tls, expected,
            "{name}: only its own key and the CA certificate"
        );
        // A service runs as the identity it mounts.
        if let Some(command) = service["command"].as_sequence() {
            let args: Vec<&str> = command.iter().filter_map(|a| a.as_str()).collect();
            let at = args
                .iter()
                .position(|a| *a == "--zenoh-config")
                .unwrap_or_else(|| panic!("{name} passes --zenoh-config"));
            assert_eq!(args[at + 1], format!("/tls/{config}"), "{name}");
        }
        checked.push(format!("{name}={id}"));
    }
    assert_eq!(
        checked,
        [
            "router-core=router-core",
            "router-site=router-site",
            "authority=authority",
            "recorder=recorder",
            "renderer-0=renderer",
            "renderer-1=renderer",
            "eais-worker=eais-worker",
            "gateway-alice=gateway-alice",
            "gateway-bob=gateway-bob",
            "console=console",
            "site-probe=gateway-alice",
        ]
    );
}

/// `gen-certs.sh`: the CA's key is written only to its own folder (mode 700, the key 600),
/// every private key in the output is the owner's only (600), certificates are readable.
#[test]
fn gen_certs_keeps_the_ca_key_apart_and_every_private_key_owner_only() {
    use std::os::unix::fs::PermissionsExt;
    let dir = mate_tests::temp_dir("gen-certs-modes");
    let out = dir.join("out");
    let run = || {
        let status = std::process::Command::new(repo_root().join("deploy/tls/gen-certs.sh"))
            .arg(&out)
            .output()
            .expect("run gen-certs.sh (needs openssl)");
        assert!(
            status.status.success(),
            "gen-certs.sh: {}",
            String::from_utf8_lossy(&status.stderr)
        );
    };
    run();
    // A CA key left in the output folder (as an earlier version wrote it) is taken out by a
    // re-run, which reuses the CA and keeps the modes.
    std::fs::write(out.join("ca.key"), "stray").expect("write");
    run();
    let mode = |p: &Path| {
        std::fs::metadata(p)
            .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
            .permissions()
            .mode()
            & 0o777
    };
    let ca = dir.join("out.ca");
    assert_eq!(mode(&ca), 0o700);
    assert_eq!(mode(&ca.join("ca.key")), 0o600);
    assert_eq!(mode(&out), 0o700);
    let mut keys = Vec::new();
    for entry in std::fs::read_dir(&out).expect("out") {
        let path = entry.expect("entry").path();
        let file = path
            .file_name()
            .and_then(|n| n.to_str())
            .expect("name")
            .to_owned();
        assert_ne!(file, "ca.key", "the CA key is in the folder the hosts get");
        assert!(
            !file.ends_with(".srl"),
            "the CA's serial stays with the CA: {file}"
        );
        if file.ends_with(".key") {
            assert_eq!(mode(&path), 0o600, "{file}");
            keys.push(file);
        } else if file.ends_with(".crt") {
            assert_eq!(mode(&path), 0o644, "{file}");
        }
    }
    keys.sort();
    let assignment =
        Assignment::load(&repo_root().join("deploy/config/assignment.toml")).expect("assignment");
    let mut expected: Vec<String> = assignment
        .services
        .iter()
        .chain([
            &assignment.renderer,
            &assignment.core_router.cn,
            &assignment.site_router.cn,
        ])
        .chain(assignment.gateway.iter().map(|g| &g.cn))
        .map(|cn| format!("{cn}.key"))
        .collect();
    expected.sort();
    assert_eq!(keys, expected, "one key per identity of the assignment");
    // The certificates still chain to the CA whose key was kept apart.
    let verify = std::process::Command::new("openssl")
        .args(["verify", "-CAfile"])
        .arg(out.join("ca.crt"))
        .arg(out.join("gateway-alice.crt"))
        .output()
        .expect("openssl verify");
    assert!(
        verify.status.success(),
        "{}",
        String::from_utf8_lossy(&verify.stdout)
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// The plain configs of `deploy/zenoh/` bound messages as the generated ones do, for every
/// session: the same per-key table (`mate_deploy_policy::limits`) and the core's transport bound.
#[test]
fn the_plain_zenoh_configs_carry_the_generated_size_limits() {
    use mate_deploy_policy::limits;
    let expected = limits::low_pass_filter(&limits::size_limits_any_session());
    let dir = repo_root().join("deploy/zenoh");
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).expect("deploy/zenoh") {
        let path = entry.expect("entry").path();
        if path.extension().is_none_or(|e| e != "json5") {
            continue;
        }
        let config = zenoh::Config::from_file(&path).expect("a Zenoh config");
        let read = |key: &str| -> serde_json::Value {
            serde_json::from_str(&config.get_json(key).expect("a known key")).expect("JSON")
        };
        assert_eq!(
            read("transport/link/rx/max_message_size"),
            serde_json::json!(limits::Side::Core.max_message_size()),
            "{}",
            path.display()
        );
        let filters = read("low_pass_filter");
        let filters = filters.as_array().expect("a list");
        let want = expected.as_array().expect("a list");
        let fields = ["id", "messages", "key_exprs", "size_limit"];
        let project = |f: &serde_json::Value| -> Vec<serde_json::Value> {
            fields.iter().map(|k| f[*k].clone()).collect()
        };
        assert_eq!(
            filters.iter().map(project).collect::<Vec<_>>(),
            want.iter().map(project).collect::<Vec<_>>(),
            "{}: copy low_pass_filter from this:\n{}",
            path.display(),
            serde_json::to_string_pretty(&expected).expect("json")
        );
        checked += 1;
    }
    assert_eq!(checked, 2);
}
