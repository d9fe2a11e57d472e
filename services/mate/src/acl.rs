//! Router access control generated from the operator → robot assignment (`mate acl`).
//!
//! A deployment's [`Assignment`] (`deploy/config/assignment.toml`) names the certificate common
//! name of every party; [`generate`] turns it into the Zenoh JSON5 configs of the two routers
//! (the core router beside the authority, the edge router of the remote site) and one client
//! config per identity, all with mutual TLS. Zenoh 1.10's access control is static and matches
//! common names exactly, so the rules are written out per gateway:
//!
//! - a gateway may put only `robot/{r}/cmd` of its own robot, query only the clock, the scene and
//!   its own robot's `control/claim/{r}` and `control/leave/{r}`, and read only the ticks, its own
//!   robot's state and cameras and the authority's liveliness, all in its own session;
//! - renderers (one pool identity) may put only camera frames and calibrations and read the
//!   session;
//! - the mesh's own services and the other router may do anything (the edge router filters its
//!   gateways before anything reaches the core).
//!
//! The ACL applies only on the router where it is configured: gateways must be clients of the
//! edge router (a peer would bypass it), with scouting and gossip off. Rules use no `**` across
//! `@` chunks; the mesh declares no zenoh-ext advanced publishers (`…/@adv/…`), so none need a
//! rule, and any such declaration is refused by the default deny.

use mate_keyspace::{Keys, Role};
use mate_mesh::Lane;
use serde::Deserialize;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// Who is who in a deployment (`deploy/config/assignment.toml`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Assignment {
    /// Session id every rule is scoped to.
    pub session: String,
    /// Common names of the mesh's own services (authority, recorder, EAIS worker, console):
    /// full access on the core router.
    pub services: Vec<String>,
    /// Common name shared by the renderer pool (camera frames and calibrations only).
    pub renderer: String,
    /// The core router (beside the authority).
    pub core_router: RouterSpec,
    /// The edge router of the remote site (the gateways' only way in).
    pub site_router: RouterSpec,
    /// One entry per operator: the common name of its gateway's certificate and its robot.
    pub gateway: Vec<GatewaySpec>,
    /// How fast a dead router or client is noticed and a link replaced (defaults when absent).
    #[serde(default)]
    pub links: LinkTimings,
}

/// Failure detection and reconnection of every generated config (`[links]`).
///
/// Zenoh's defaults (10 s lease, reconnect attempts backing off to 4 s) leave a gateway whose
/// router died waiting on TCP's retransmission backoff: in the Compose fault test the gateways
/// were driven again 0.1–3.9 s after the site router was back, depending on where the backoff
/// stood. Each party expires a silent link after the lease *the other side announces*, so every
/// config announces the same lease.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkTimings {
    /// Lease every party announces (ms): its links are dropped after this long without a
    /// message from it (keep-alives go out four times per lease when there is no data).
    pub lease_ms: u64,
    /// Longest wait between two attempts to reconnect (ms); the first attempt is immediate,
    /// the next after 100 ms (or this, if smaller), doubling up to this.
    pub reconnect_max_ms: u64,
}

impl Default for LinkTimings {
    fn default() -> Self {
        Self {
            lease_ms: 2_000,
            reconnect_max_ms: 500,
        }
    }
}

/// One router of the deployment.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RouterSpec {
    /// Common name (and DNS name) of its certificate.
    pub cn: String,
    /// Endpoint it listens on, e.g. `tls/0.0.0.0:7447`.
    pub listen: String,
    /// Endpoint others use to reach it, e.g. `tls/router-core:7447`.
    pub endpoint: String,
}

/// One operator's gateway.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GatewaySpec {
    /// The operator (for the record; rules go by the common name).
    pub operator: String,
    /// Common name of the gateway's client certificate.
    pub cn: String,
    /// The one robot it may drive.
    pub robot: u32,
}

/// What went wrong generating the configs.
#[derive(Debug, thiserror::Error)]
pub enum AclError {
    /// The assignment file cannot be read.
    #[error("cannot read {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The assignment file is not a valid assignment.
    #[error("invalid assignment {path}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: toml::de::Error,
    },
    /// The assignment is inconsistent.
    #[error("invalid assignment: {0}")]
    Invalid(String),
    /// A key could not be built.
    #[error("invalid key")]
    Key(#[from] mate_keyspace::KeyError),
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

impl Assignment {
    /// Reads and checks an assignment file.
    pub fn load(path: &Path) -> Result<Self, AclError> {
        let text = std::fs::read_to_string(path).map_err(|source| AclError::Read {
            path: path.to_owned(),
            source,
        })?;
        let assignment: Assignment = toml::from_str(&text).map_err(|source| AclError::Parse {
            path: path.to_owned(),
            source,
        })?;
        assignment.check()?;
        Ok(assignment)
    }

    /// One robot per gateway, one gateway per robot, and no common name used twice.
    pub fn check(&self) -> Result<(), AclError> {
        Keys::new(&self.session)?;
        let mut names: Vec<&str> = self.services.iter().map(String::as_str).collect();
        names.extend([
            self.renderer.as_str(),
            self.core_router.cn.as_str(),
            self.site_router.cn.as_str(),
        ]);
        names.extend(self.gateway.iter().map(|g| g.cn.as_str()));
        let mut sorted = names.clone();
        sorted.sort_unstable();
        if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
            return Err(AclError::Invalid(format!(
                "common name `{}` is used twice",
                w[0]
            )));
        }
        if let Some(bad) = names.iter().find(|n| !valid_cn(n)) {
            return Err(AclError::Invalid(format!(
                "common name `{bad}` must be [A-Za-z0-9-]+ (it is also a file name)"
            )));
        }
        let mut robots: Vec<u32> = self.gateway.iter().map(|g| g.robot).collect();
        robots.sort_unstable();
        if let Some(w) = robots.windows(2).find(|w| w[0] == w[1]) {
            return Err(AclError::Invalid(format!(
                "robot {} is assigned to two gateways",
                w[0]
            )));
        }
        let LinkTimings {
            lease_ms,
            reconnect_max_ms,
        } = self.links;
        if !(500..=600_000).contains(&lease_ms) || !(10..=600_000).contains(&reconnect_max_ms) {
            return Err(AclError::Invalid(format!(
                "links: lease_ms must be in [500, 600000] and reconnect_max_ms in [10, 600000] (got {lease_ms}, {reconnect_max_ms})"
            )));
        }
        Ok(())
    }
}

fn valid_cn(name: &str) -> bool {
    !name.is_empty() && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-')
}

const ALL_MESSAGES: [&str; 9] = [
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_token",
    "liveliness_query",
    "declare_liveliness_subscriber",
];

fn rule(id: &str, flow: &str, messages: &[&str], keys: &[String]) -> Value {
    json!({
        "id": id,
        "permission": "allow",
        "flows": [flow],
        "messages": messages,
        "key_exprs": keys,
    })
}

fn subject(id: &str, cn: &str) -> Value {
    json!({ "id": id, "cert_common_names": [cn] })
}

/// The rules of gateway `g`: its own robot's keys of its own session, nothing else.
fn gateway_rules(keys: &Keys, g: &GatewaySpec) -> Result<Vec<Value>, AclError> {
    let r = g.robot;
    let id = |what: &str| format!("gateway-{}-{what}", g.cn);
    let reads = vec![keys.tick(), keys.robot_state(r), keys.robot_cameras(r)];
    let queries = vec![
        keys.control_clock(),
        keys.control_scene(),
        keys.control_claim_robot(r),
        keys.control_leave_robot(r),
    ];
    let authority_alive = vec![keys.alive_role(Role::Authority)];
    let mut replies = queries.clone();
    replies.extend(authority_alive.clone());
    Ok(vec![
        rule(&id("put"), "ingress", &["put"], &[keys.robot_cmd(r)]),
        rule(&id("subscribe"), "ingress", &["declare_subscriber"], &reads),
        rule(&id("query"), "ingress", &["query"], &queries),
        rule(
            &id("alive"),
            "ingress",
            &["liveliness_token"],
            &[keys.alive(Role::Gateway, &format!("robot{r}"))?],
        ),
        rule(
            &id("alive-query"),
            "ingress",
            &["liveliness_query", "declare_liveliness_subscriber"],
            &authority_alive,
        ),
        rule(&id("receive"), "egress", &["put"], &reads),
        rule(&id("replies"), "egress", &["reply"], &replies),
        rule(
            &id("authority-alive"),
            "egress",
            &["liveliness_token"],
            &authority_alive,
        ),
        // Who subscribes to its commands and who answers its queries, so that its publisher and
        // queries are routed; these are declarations, not data.
        rule(
            &id("routes"),
            "egress",
            &["declare_subscriber", "declare_queryable"],
            &[
                keys.robot_cmd_all(),
                keys.robot_cmd(r),
                keys.control_claim(),
            ]
            .into_iter()
            .chain(queries.clone())
            .chain([keys.control_leave()])
            .collect::<Vec<_>>(),
        ),
    ])
}

/// The renderer pool: reads its session, writes camera keys only, queries only the scene (no
/// claim: a renderer's credentials must not take an unclaimed robot), and serves offline
/// re-render leases: it may declare a queryable and reply on `render/lease/*` only, and
/// receives the coordinator's lease queries there. Puts stay camera keys only.
fn renderer_rules(keys: &Keys) -> Result<Vec<Value>, AclError> {
    let session = vec![keys.everything()];
    let leases = vec![keys.render_lease_all()];
    Ok(vec![
        // Frames and their calibrations: what a renderer makes, and nothing else.
        rule(
            "renderer-put",
            "ingress",
            &["put"],
            &[keys.camera_all(), keys.calibration_all()],
        ),
        rule(
            "renderer-read",
            "ingress",
            &[
                "declare_subscriber",
                "liveliness_query",
                "declare_liveliness_subscriber",
            ],
            &session,
        ),
        rule(
            "renderer-query",
            "ingress",
            &["query"],
            &[keys.control_scene()],
        ),
        rule(
            "renderer-alive",
            "ingress",
            &["liveliness_token"],
            &[keys.alive_role(Role::Renderer)],
        ),
        rule(
            "renderer-lease-serve",
            "ingress",
            &["declare_queryable", "reply"],
            &leases,
        ),
        rule("renderer-lease-receive", "egress", &["query"], &leases),
        rule(
            "renderer-receive",
            "egress",
            &[
                "put",
                "reply",
                "liveliness_token",
                "declare_subscriber",
                "declare_queryable",
            ],
            &session,
        ),
    ])
}

fn trusted_rules() -> Vec<Value> {
    let all = vec!["**".to_owned()];
    vec![
        rule("trusted-in", "ingress", &ALL_MESSAGES, &all),
        rule("trusted-out", "egress", &ALL_MESSAGES, &all),
    ]
}

fn ids(rules: &[Value]) -> Vec<Value> {
    rules.iter().map(|r| r["id"].clone()).collect()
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

/// The `transport/link` section: TLS for `cn`, the lease of `links`, deep data queues.
fn link_section(tls_dir: &str, cn: &str, listen: bool, links: &LinkTimings) -> Value {
    json!({
        "tx": {
            "queue": { "size": { "data": 16 } },
            "lease": links.lease_ms,
            "keep_alive": 4,
        },
        "tls": tls_section(tls_dir, cn, listen),
    })
}

fn router_config(
    spec: &RouterSpec,
    connect: &[String],
    links: &LinkTimings,
    tls_dir: &str,
    rules: Vec<Value>,
    policies: Vec<Value>,
    subjects: Vec<Value>,
) -> Value {
    json!({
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
            "link": link_section(tls_dir, &spec.cn, true, links),
        },
        "access_control": {
            "enabled": true,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        },
    })
}

/// A client of `router` with the certificate of `cn`.
fn client_config(router: &RouterSpec, links: &LinkTimings, tls_dir: &str, cn: &str) -> Value {
    json!({
        "mode": "client",
        "connect": connect_section(std::slice::from_ref(&router.endpoint), links),
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": {
            "unicast": { "max_links": 1 },
            "link": link_section(tls_dir, cn, false, links),
        },
    })
}

/// Every generated file: name → JSON5 text (valid JSON).
pub fn generate(a: &Assignment, tls_dir: &str) -> Result<Vec<(String, String)>, AclError> {
    a.check()?;
    let keys = Keys::new(&a.session)?;
    let trusted = trusted_rules();

    // The core router: services, the renderer pool and the site router.
    let mut core_rules = trusted.clone();
    let renderer = renderer_rules(&keys)?;
    core_rules.extend(renderer.clone());
    let mut core_subjects: Vec<Value> = a
        .services
        .iter()
        .map(|cn| subject(&format!("service-{cn}"), cn))
        .collect();
    core_subjects.push(subject("peer-router", &a.site_router.cn));
    let trusted_ids: Vec<Value> = core_subjects.iter().map(|s| s["id"].clone()).collect();
    core_subjects.push(subject("renderer-pool", &a.renderer));
    let core_policies = vec![
        json!({ "id": "trusted", "rules": ids(&trusted), "subjects": trusted_ids }),
        json!({ "id": "renderers", "rules": ids(&renderer), "subjects": ["renderer-pool"] }),
    ];
    let core = router_config(
        &a.core_router,
        &[],
        &a.links,
        tls_dir,
        core_rules,
        core_policies,
        core_subjects,
    );

    // The site router: its gateways, each to its own robot, and the core router.
    let mut site_rules = trusted.clone();
    let mut site_subjects = vec![subject("peer-router", &a.core_router.cn)];
    let mut site_policies =
        vec![json!({ "id": "trusted", "rules": ids(&trusted), "subjects": ["peer-router"] })];
    for g in &a.gateway {
        let rules = gateway_rules(&keys, g)?;
        let sid = format!("gateway-{}", g.cn);
        site_policies.push(json!({
            "id": format!("robot-{}-{}", g.robot, g.cn),
            "rules": ids(&rules),
            "subjects": [sid],
        }));
        site_subjects.push(subject(&sid, &g.cn));
        site_rules.extend(rules);
    }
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
        site_rules,
        site_policies,
        site_subjects,
    );

    let mut files = vec![
        (format!("{}.json5", a.core_router.cn), core),
        (format!("{}.json5", a.site_router.cn), site),
    ];
    for cn in a.services.iter().chain([&a.renderer]) {
        files.push((
            format!("client-{cn}.json5"),
            client_config(&a.core_router, &a.links, tls_dir, cn),
        ));
    }
    for g in &a.gateway {
        files.push((
            format!("client-{}.json5", g.cn),
            client_config(&a.site_router, &a.links, tls_dir, &g.cn),
        ));
    }
    let header = "// Generated by `mate acl` from the operator → robot assignment; do not edit.\n";
    files
        .into_iter()
        .map(|(name, value)| {
            let text = serde_json::to_string_pretty(&value)
                .map_err(|e| AclError::Invalid(format!("cannot serialize {name}: {e}")))?;
            Ok((name, format!("{header}{text}\n")))
        })
        .collect()
}

/// Writes every generated file into `out`; returns their paths.
pub fn write(a: &Assignment, tls_dir: &str, out: &Path) -> Result<Vec<PathBuf>, AclError> {
    std::fs::create_dir_all(out).map_err(|source| AclError::Write {
        path: out.to_owned(),
        source,
    })?;
    generate(a, tls_dir)?
        .into_iter()
        .map(|(name, text)| {
            let path = out.join(name);
            std::fs::write(&path, text).map_err(|source| AclError::Write {
                path: path.clone(),
                source,
            })?;
            Ok(path)
        })
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn assignment() -> Assignment {
        toml::from_str(
            r#"
            session = "s"
            services = ["authority", "recorder"]
            renderer = "renderer"
            core_router = { cn = "router-core", listen = "tls/0.0.0.0:7447", endpoint = "tls/router-core:7447" }
            site_router = { cn = "router-site", listen = "tls/0.0.0.0:7447", endpoint = "tls/router-site:7447" }
            [[gateway]]
            operator = "alice"
            cn = "gateway-alice"
            robot = 0
            [[gateway]]
            operator = "bob"
            cn = "gateway-bob"
            robot = 1
            "#,
        )
        .unwrap()
    }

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
    fn renderers_may_serve_leases_but_put_only_camera_frames_and_calibrations() {
        let files = generate(&assignment(), "/tls").unwrap();
        let core: Value =
            serde_json::from_str(files[0].1.split_once('\n').expect("header").1).expect("json");
        let rules: Vec<&Value> = core["access_control"]["rules"]
            .as_array()
            .expect("rules")
            .iter()
            .filter(|r| {
                r["id"]
                    .as_str()
                    .is_some_and(|id| id.starts_with("renderer-"))
            })
            .collect();
        let has = |flow: &str, message: &str, key: &str| {
            rules.iter().any(|r| {
                r["flows"]
                    .as_array()
                    .is_some_and(|f| f.iter().any(|x| x == flow))
                    && r["messages"]
                        .as_array()
                        .is_some_and(|m| m.iter().any(|x| x == message))
                    && r["key_exprs"]
                        .as_array()
                        .is_some_and(|k| k.iter().any(|x| x == key))
            })
        };
        let leases = "mate/v1/s/render/lease/*";
        assert!(has("ingress", "declare_queryable", leases));
        assert!(has("ingress", "reply", leases));
        assert!(has("egress", "query", leases));
        // Every put a renderer may make is on a camera frame or calibration key.
        for r in &rules {
            let ingress = r["flows"]
                .as_array()
                .expect("flows")
                .iter()
                .any(|x| x == "ingress");
            let puts = r["messages"]
                .as_array()
                .expect("messages")
                .iter()
                .any(|x| x == "put");
            if ingress && puts {
                assert_eq!(
                    r["key_exprs"],
                    json!([
                        "mate/v1/s/robot/*/camera/*",
                        "mate/v1/s/robot/*/calibration/*"
                    ])
                );
            }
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

    #[test]
    fn a_gateway_may_write_only_its_own_robots_command_key() {
        let files = generate(&assignment(), "/tls").unwrap();
        let site: Value = serde_json::from_str(
            files[1].1.split_once('\n').unwrap().1, // past the comment line
        )
        .unwrap();
        let rules = site["access_control"]["rules"].as_array().unwrap();
        let puts: Vec<&Value> = rules
            .iter()
            .filter(|r| {
                r["id"]
                    .as_str()
                    .unwrap()
                    .starts_with("gateway-gateway-alice")
            })
            .filter(|r| r["flows"] == json!(["ingress"]) && r["messages"] == json!(["put"]))
            .collect();
        assert_eq!(puts.len(), 1);
        assert_eq!(puts[0]["key_exprs"], json!(["mate/v1/s/robot/0/cmd"]));
        let all_keys: Vec<&str> = rules
            .iter()
            .filter(|r| {
                r["id"]
                    .as_str()
                    .unwrap()
                    .starts_with("gateway-gateway-alice")
            })
            .flat_map(|r| r["key_exprs"].as_array().unwrap())
            .map(|k| k.as_str().unwrap())
            .collect();
        assert!(all_keys.iter().all(|k| k.starts_with("mate/v1/s/")));
        assert!(!all_keys.iter().any(|k| k.contains("/robot/1/")));
        assert!(!all_keys.iter().any(|k| k.contains("claim/1")));
    }

    #[test]
    fn a_robot_assigned_twice_is_refused() {
        let mut a = assignment();
        a.gateway[1].robot = 0;
        assert!(matches!(a.check(), Err(AclError::Invalid(_))));
        let mut a = assignment();
        a.gateway[1].cn = "gateway-alice".into();
        assert!(matches!(a.check(), Err(AclError::Invalid(_))));
    }
}
