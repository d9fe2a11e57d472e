//! Every deploy file is loaded by a test: Zenoh JSON5 configs by Zenoh itself, service configs
//! by their typed (deny_unknown_fields) parsers.

use mate_tests::repo_root;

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

#[test]
fn every_service_config_parses() {
    let dir = repo_root().join("deploy/config");
    for entry in std::fs::read_dir(&dir).expect("deploy/config") {
        let path = entry.expect("entry").path();
        let text = std::fs::read_to_string(&path).expect("read");
        let name = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or_default()
            .to_owned();
        let result = match name.as_str() {
            "authority" => toml::from_str::<mate_authority::AuthorityConfig>(&text).map(|_| ()),
            "renderer" => toml::from_str::<mate_renderer::RendererConfig>(&text).map(|_| ()),
            other => panic!("no parser registered for deploy/config/{other}.toml"),
        };
        result.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
}
