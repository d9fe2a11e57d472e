//! Every deploy file is loaded by a test: Zenoh JSON5 configs by Zenoh itself, service configs
//! by the loader `mate <service> --config` uses into their typed (deny_unknown_fields) configs,
//! the Compose file and the Kubernetes manifests as YAML checked against what they must
//! reference.

use mate_deploy_policy::Assignment;
use mate_tests::repo_root;
use std::path::{Path, PathBuf};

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

#[test]
fn every_kubernetes_manifest_parses_and_references_what_exists() {
    let dir = repo_root().join("deploy/k8s");
    let generated = generated_zenoh_configs();
    let mut kinds = Vec::new();
    let mut deployments = Vec::new();
    for entry in std::fs::read_dir(&dir).expect("deploy/k8s") {
        let path = entry.expect("entry").path();
        if path.extension().is_none_or(|e| e != "yaml") {
            continue;
        }
        for doc in yaml_docs(&path) {
            let kind = doc["kind"]
                .as_str()
                .unwrap_or_else(|| panic!("{}: no kind", path.display()));
            assert!(
                doc["apiVersion"].as_str().is_some(),
                "{}: no apiVersion",
                path.display()
            );
            let name = doc["metadata"]["name"]
                .as_str()
                .expect("metadata.name")
                .to_owned();
            let mut named = Vec::new();
            tls_configs_named(&doc, &mut named);
            for config in named {
                assert!(
                    generated.contains(&config),
                    "{}: /tls/{config} is not generated",
                    path.display()
                );
            }
            if kind == "Deployment" {
                let selector = &doc["spec"]["selector"]["matchLabels"];
                let labels = &doc["spec"]["template"]["metadata"]["labels"];
                for (k, v) in selector.as_mapping().expect("selector") {
                    assert_eq!(
                        &labels[k], v,
                        "{name}: the selector must match the pod labels"
                    );
                }
                deployments.push(name.clone());
            }
            if kind == "HorizontalPodAutoscaler" {
                let target = doc["spec"]["scaleTargetRef"]["name"]
                    .as_str()
                    .expect("target")
                    .to_owned();
                kinds.push(format!("hpa->{target}"));
            }
            kinds.push(format!("{kind}/{name}"));
        }
    }
    for needed in [
        "Deployment/router-core",
        "Service/router-core",
        "Deployment/authority",
        "Deployment/renderer",
        "HorizontalPodAutoscaler/renderer",
    ] {
        assert!(
            kinds.iter().any(|k| k == needed),
            "deploy/k8s lacks {needed}: {kinds:?}"
        );
    }
    for k in kinds.iter().filter_map(|k| k.strip_prefix("hpa->")) {
        assert!(
            deployments.iter().any(|d| d == k),
            "the autoscaler targets a missing Deployment {k}"
        );
    }
}
