//! The generated Zenoh configs: the two routers (listeners, uplinks, access control) and one
//! client per identity, all on mutual TLS with the same lease and reconnection timings, and all
//! with the message size limits of [`crate::limits`] (the site router also limits how often each
//! gateway queries the authority).

use crate::limits::{self, Side};
use crate::rules::{gateway_rules, ids, renderer_rules, subject, trusted_rules};
use crate::{Assignment, AssignmentError, LinkTimings, RouterSpec};
use mate_keyspace::Keys;
use mate_mesh::Lane;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// Why the configs could not be generated or written.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// The assignment does not hold together.
    #[error("unusable assignment")]
    Assignment(#[from] AssignmentError),
    /// A rule's key could not be built.
    #[error("invalid key in a rule")]
    Key(#[from] mate_keyspace::KeyError),
    /// A generated config could not be serialized.
    #[error("cannot serialize {name}")]
    Serialize {
        /// The file it was meant for.
        name: String,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
    /// An output file cannot be written.
    #[error("cannot write {path}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// The `transport/link/tls` section for identity `cn` with the certificates of `gen-certs.sh`
/// under `dir`; with `listen`, also the listener's key and certificate (routers).
pub fn tls_section(dir: &str, cn: &str, listen: bool) -> Value {
    // `enable_mtls` makes a listener demand client certificates and a connector present its own.
    let mut tls = json!({
        "root_ca_certificate": format!("{dir}/ca.crt"),
        "connect_private_key": format!("{dir}/{cn}.key"),
        "connect_certificate": format!("{dir}/{cn}.crt"),
        "enable_mtls": true,
    });
    if listen {
        tls["listen_private_key"] = json!(format!("{dir}/{cn}.key"));
        tls["listen_certificate"] = json!(format!("{dir}/{cn}.crt"));
    }
    tls
}

/// The `connect` section: `endpoints`, retried per `links`.
fn connect_section(endpoints: &[String], links: &LinkTimings) -> Value {
    json!({
        "endpoints": endpoints,
        "retry": {
            "period_init_ms": links.reconnect_max_ms.min(100),
            "period_max_ms": links.reconnect_max_ms,
            "period_increase_factor": 2,
        },
    })
}

/// The `transport/link` section: TLS for `cn`, the lease of `links`, deep data queues, and the
/// largest message `side` reassembles (Zenoh's default is 1 GiB).
fn link_section(tls_dir: &str, cn: &str, listen: bool, links: &LinkTimings, side: Side) -> Value {
    json!({
        "tx": {
            "queue": { "size": { "data": 16 } },
            "lease": links.lease_ms,
            "keep_alive": 4,
        },
        "rx": { "max_message_size": side.max_message_size() },
        "tls": tls_section(tls_dir, cn, listen),
    })
}

/// What a router's access control is made of.
struct AccessControl {
    rules: Vec<Value>,
    policies: Vec<Value>,
    subjects: Vec<Value>,
}

/// Where a router stands and what its clients and peers are: its size limits, and whether it
/// limits the gateways' queries.
struct Placement<'a> {
    side: Side,
    keys: &'a Keys,
}

fn router_config(
    spec: &RouterSpec,
    connect: &[String],
    links: &LinkTimings,
    tls_dir: &str,
    acl: AccessControl,
    at: &Placement<'_>,
) -> Value {
    let mut config = json!({
        "mode": "router",
        "listen": { "endpoints": [spec.listen] },
        "connect": connect_section(connect, links),
        // Nothing joins by discovery: every link is a configured, authenticated TLS link.
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": {
            // The hop between the routers has one link per lane (`mate_mesh::Lane`). Extra links
            // join the transport of the first (Zenoh's multilink handshake proves the same
            // peer) and the access-control subjects are taken once, from that first link's
            // certificate, so a client cannot widen its rights by opening more links.
            "unicast": { "max_links": Lane::ALL.len() },
            "link": link_section(tls_dir, &spec.cn, true, links, at.side),
        },
        "access_control": {
            "enabled": true,
            "default_permission": "deny",
            "rules": acl.rules,
            "subjects": acl.subjects,
            "policies": acl.policies,
        },
        "low_pass_filter": limits::low_pass_filter(&limits::size_limits(at.keys)),
    });
    if at.side == Side::Site {
        // Each gateway is a transport of its own here (on the core router they all arrive
        // through the site router's one), so the interval applies per gateway.
        config["downsampling"] = limits::downsampling(&limits::gateway_query_rates(at.keys));
    }
    config
}

/// A client of `router` with the certificate of `cn`. Its own size limits drop an oversized
/// message before it is sent, and bound what it accepts should its router be misconfigured.
fn client_config(
    router: &RouterSpec,
    links: &LinkTimings,
    tls_dir: &str,
    cn: &str,
    at: &Placement<'_>,
) -> Value {
    json!({
        "mode": "client",
        "connect": connect_section(std::slice::from_ref(&router.endpoint), links),
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": {
            "unicast": { "max_links": 1 },
            "link": link_section(tls_dir, cn, false, links, at.side),
        },
        "low_pass_filter": limits::low_pass_filter(&limits::size_limits(at.keys)),
    })
}

/// The core router's access control: services, the renderer pool and the site router.
fn core_access(a: &Assignment, keys: &Keys) -> AccessControl {
    let trusted = trusted_rules();
    let renderer = renderer_rules(keys);
    let mut rules = trusted.clone();
    rules.extend(renderer.clone());
    let mut subjects: Vec<Value> = a
        .services
        .iter()
        .map(|cn| subject(&format!("service-{cn}"), cn))
        .collect();
    subjects.push(subject("peer-router", &a.site_router.cn));
    let trusted_ids: Vec<Value> = subjects.iter().map(|s| s["id"].clone()).collect();
    subjects.push(subject("renderer-pool", &a.renderer));
    let policies = vec![
        json!({ "id": "trusted", "rules": ids(&trusted), "subjects": trusted_ids }),
        json!({ "id": "renderers", "rules": ids(&renderer), "subjects": ["renderer-pool"] }),
    ];
    AccessControl {
        rules,
        policies,
        subjects,
    }
}

/// The site router's access control: its gateways, each to its own robot, and the core router.
fn site_access(a: &Assignment, keys: &Keys) -> Result<AccessControl, PolicyError> {
    let trusted = trusted_rules();
    let mut rules = trusted.clone();
    let mut subjects = vec![subject("peer-router", &a.core_router.cn)];
    let mut policies =
        vec![json!({ "id": "trusted", "rules": ids(&trusted), "subjects": ["peer-router"] })];
    for g in &a.gateway {
        let gateway = gateway_rules(keys, g)?;
        let sid = format!("gateway-{}", g.cn);
        policies.push(json!({
            "id": format!("robot-{}-{}", g.robot, g.cn),
            "rules": ids(&gateway),
            "subjects": [sid],
        }));
        subjects.push(subject(&sid, &g.cn));
        rules.extend(gateway);
    }
    Ok(AccessControl {
        rules,
        policies,
        subjects,
    })
}

/// Every generated file: name → JSON5 text (valid JSON).
pub fn generate(a: &Assignment, tls_dir: &str) -> Result<Vec<(String, String)>, PolicyError> {
    a.check()?;
    let keys = Keys::new(&a.session)?;
    let (core_side, site_side) = (
        Placement {
            side: Side::Core,
            keys: &keys,
        },
        Placement {
            side: Side::Site,
            keys: &keys,
        },
    );
    let core = router_config(
        &a.core_router,
        &[],
        &a.links,
        tls_dir,
        core_access(a, &keys),
        &core_side,
    );
    // The long-haul hop: one link per lane, so commands and ticks never queue behind a lost
    // segment of the camera streams, and a command's two copies cross on two links.
    let uplinks: Vec<String> = Lane::ALL
        .iter()
        .map(|lane| lane.endpoint(&a.core_router.endpoint))
        .collect();
    let site = router_config(
        &a.site_router,
        &uplinks,
        &a.links,
        tls_dir,
        site_access(a, &keys)?,
        &site_side,
    );

    let mut files = vec![
        (format!("{}.json5", a.core_router.cn), core),
        (format!("{}.json5", a.site_router.cn), site),
    ];
    for cn in a.services.iter().chain([&a.renderer]) {
        files.push((
            format!("client-{cn}.json5"),
            client_config(&a.core_router, &a.links, tls_dir, cn, &core_side),
        ));
    }
    for g in &a.gateway {
        files.push((
            format!("client-{}.json5", g.cn),
            client_config(&a.site_router, &a.links, tls_dir, &g.cn, &site_side),
        ));
    }
    let header = "// Generated by `mate acl` from the operator → robot assignment; do not edit.\n";
    files
        .into_iter()
        .map(|(name, value)| match serde_json::to_string_pretty(&value) {
            Ok(text) => Ok((name, format!("{header}{text}\n"))),
            Err(source) => Err(PolicyError::Serialize { name, source }),
        })
        .collect()
}

/// Writes every generated file into `out`; returns their paths.
pub fn write(a: &Assignment, tls_dir: &str, out: &Path) -> Result<Vec<PathBuf>, PolicyError> {
    std::fs::create_dir_all(out).map_err(|source| PolicyError::Write {
        path: out.to_owned(),
        source,
    })?;
    generate(a, tls_dir)?
        .into_iter()
        .map(|(name, text)| {
            let path = out.join(name);
            std::fs::write(&path, text).map_err(|source| PolicyError::Write {
                path: path.clone(),
                source,
            })?;
            Ok(path)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_assignment as assignment;

    #[test]
    fn every_generated_config_is_a_zenoh_config() {
        let files = generate(&assignment(), "/tls").unwrap();
        assert_eq!(files.len(), 2 + 3 + 2);
        for (name, text) in files {
            let dir = std::env::temp_dir().join(format!("mate-acl-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let path = dir.join(&name);
            std::fs::write(&path, text).unwrap();
            zenoh::Config::from_file(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }

    #[test]
    fn the_site_router_reaches_the_core_on_one_link_per_lane() {
        let files = generate(&assignment(), "/tls").unwrap();
        let json = |i: usize| -> Value {
            serde_json::from_str(files[i].1.split_once('\n').unwrap().1).unwrap()
        };
        let (core, site) = (json(0), json(1));
        let uplinks: Vec<&str> = site["connect"]["endpoints"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e.as_str().unwrap())
            .collect();
        assert_eq!(
            uplinks,
            [
                "tls/router-core:7447?prio=0-7",
                "tls/router-core:7447?prio=1-1",
                "tls/router-core:7447?prio=2-2",
                "tls/router-core:7447?prio=3-3"
            ]
        );
        for router in [core, site] {
            assert_eq!(router["transport"]["unicast"]["max_links"], json!(4));
        }
    }

    /// Reads `key` back from the config as Zenoh itself parsed it.
    fn zenoh_json(text: &str, key: &str) -> Value {
        let config = zenoh::Config::from_json5(text).unwrap_or_else(|e| panic!("{e}"));
        serde_json::from_str(
            &config
                .get_json(key)
                .unwrap_or_else(|e| panic!("{key}: {e}")),
        )
        .unwrap()
    }

    #[test]
    fn every_generated_config_bounds_message_sizes_as_zenoh_reads_it() {
        let a = assignment();
        let keys = Keys::new(&a.session).unwrap();
        let expected = limits::low_pass_filter(&limits::size_limits(&keys));
        for (name, text) in generate(&a, "/tls").unwrap() {
            let site = name == "router-site.json5" || name.starts_with("client-gateway-");
            let side = if site { Side::Site } else { Side::Core };
            assert_eq!(
                zenoh_json(&text, "transport/link/rx/max_message_size"),
                json!(side.max_message_size()),
                "{name}"
            );
            let filters = zenoh_json(&text, "low_pass_filter");
            assert_eq!(filters.as_array().unwrap().len(), 14, "{name}");
            let command = filters
                .as_array()
                .unwrap()
                .iter()
                .find(|f| f["id"] == "size-command")
                .unwrap();
            assert_eq!(
                command["key_exprs"],
                json!(["mate/v1/s/robot/*/cmd"]),
                "{name}"
            );
            assert_eq!(command["size_limit"], json!(4096), "{name}");
            // Zenoh fills in the optional fields; ours are all there.
            for (got, want) in filters
                .as_array()
                .unwrap()
                .iter()
                .zip(expected.as_array().unwrap())
            {
                for field in ["id", "messages", "key_exprs", "size_limit"] {
                    assert_eq!(got[field], want[field], "{name}: {field}");
                }
            }
            let downsampling = zenoh_json(&text, "downsampling");
            if name == "router-site.json5" {
                let rules = &downsampling[0]["rules"];
                assert_eq!(rules.as_array().unwrap().len(), 4);
                assert_eq!(rules[0]["key_expr"], json!("mate/v1/s/control/claim/*"));
                assert_eq!(rules[0]["freq"], json!(10.0));
                assert_eq!(downsampling[0]["flows"], json!(["ingress"]));
            } else {
                assert_eq!(
                    downsampling,
                    json!([]),
                    "{name}: only the site router limits rates"
                );
            }
        }
    }

    #[test]
    fn every_party_announces_one_lease_and_reconnects_quickly() {
        let mut a = assignment();
        a.links = LinkTimings {
            lease_ms: 3_000,
            reconnect_max_ms: 250,
        };
        for (name, text) in generate(&a, "/tls").unwrap() {
            let config: Value = serde_json::from_str(text.split_once('\n').unwrap().1).unwrap();
            let tx = &config["transport"]["link"]["tx"];
            assert_eq!(tx["lease"], json!(3_000), "{name}");
            assert_eq!(tx["keep_alive"], json!(4), "{name}");
            let retry = &config["connect"]["retry"];
            assert_eq!(retry["period_init_ms"], json!(100), "{name}");
            assert_eq!(retry["period_max_ms"], json!(250), "{name}");
        }
        assert_eq!(assignment().links, LinkTimings::default());
        a.links.lease_ms = 100;
        assert!(a.check().unwrap_err().to_string().contains("lease_ms"));
    }
}
