//! The access-control rules of each identity, in Zenoh 1.10's JSON form.
//!
//! A gateway's rules name only its own robot's keys of its own session; the renderer pool's let
//! it put camera keys only and serve leases; trusted parties (the mesh's services, the other
//! router) may do anything. `zenoh_config` binds them to subjects and policies.

use crate::GatewaySpec;
use mate_keyspace::{KeyError, Keys, Role};
use serde_json::{Value, json};

/// Every message kind Zenoh's access control knows: what a trusted party may send and receive.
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

/// An access-control subject: the party whose certificate carries common name `cn`.
pub(crate) fn subject(id: &str, cn: &str) -> Value {
    json!({ "id": id, "cert_common_names": [cn] })
}

/// The rules of gateway `g`: its own robot's keys of its own session, nothing else.
pub(crate) fn gateway_rules(keys: &Keys, g: &GatewaySpec) -> Result<Vec<Value>, KeyError> {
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
pub(crate) fn renderer_rules(keys: &Keys) -> Vec<Value> {
    let session = vec![keys.everything()];
    let leases = vec![keys.render_lease_all()];
    vec![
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
    ]
}

/// Everything, both ways: the mesh's own services and the other router.
pub(crate) fn trusted_rules() -> Vec<Value> {
    let all = vec!["**".to_owned()];
    vec![
        rule("trusted-in", "ingress", &ALL_MESSAGES, &all),
        rule("trusted-out", "egress", &ALL_MESSAGES, &all),
    ]
}

/// The ids of `rules`, for a policy.
pub(crate) fn ids(rules: &[Value]) -> Vec<Value> {
    rules.iter().map(|r| r["id"].clone()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{generate, test_assignment as assignment};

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
}
