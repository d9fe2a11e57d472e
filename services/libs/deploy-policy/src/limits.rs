//! How big a message may be, per key, and how often a gateway may ask the authority something:
//! the `low_pass_filter`, `downsampling` and `transport/link/rx/max_message_size` sections of
//! every generated config ([decision 0030](../../../../docs/decisions/0030-deploy-least-privilege-and-limits.md)).
//!
//! Zenoh 1.10.2 gives three tools, and how they work decides the table:
//!
//! - `transport/link/rx/max_message_size` (default 1 GiB) bounds the defragmentation buffer of
//!   every link and priority: a message reassembled past it is dropped and the link stays up. It
//!   is the memory bound, applied before any key is known; messages under one batch (64 KiB) are
//!   never fragmented and never reach it.
//! - `low_pass_filter` drops a put, query or reply whose payload plus attachment exceeds a size
//!   for its key expression. Where several rules match a key the *smallest* limit wins, so the
//!   rules here are disjoint: one per key of the keyspace, no catch-all (a `**` rule would cap
//!   camera frames at its own size). A key no rule matches is bounded by the transport alone.
//! - `downsampling` keeps, per transport, flow and rule, only messages at least `1/freq` after
//!   the last one it let through: a minimum interval, not a token bucket. The copies of a command
//!   (one per lane, [`mate_mesh::Lane::COMMAND`]) ride one key microseconds apart, so a rate limit
//!   on `robot/{r}/cmd` would keep only the first copy: commands are bounded in size here and in
//!   rate by the authority's per-robot queue. The gateways' queries are limited on the site
//!   router, where each gateway is a transport of its own.

use mate_keyspace::Keys;
use serde_json::{Value, json};

const KIB: usize = 1 << 10;
const MIB: usize = 1 << 20;

/// The largest JPEG libjpeg-turbo can produce for the renderer's frame, two 640 × 480 eyes side by
/// side with 4:2:0 chroma subsampling (`tjBufSize(1280, 480, TJSAMP_420)`), whatever the quality
/// or content. Measured with libjpeg-turbo 2.1 (Debian 12): uniform noise 411,057 B at q80,
/// 1,214,850 B at q100; a smooth image 35,699 B at q80; rendered frames are ~100 KB.
pub const WORST_CAMERA_JPEG_BYTES: usize = 1_845_248;

/// Frames in one offline re-render chunk by default (`mate render --chunk-frames`).
pub const DEFAULT_CHUNK_FRAMES: usize = 30;

/// One size limit: the keys it covers, the messages it applies to, the bound and why.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct SizeLimit {
    /// Rule id (unique in a config).
    pub id: &'static str,
    /// Key expressions covered (disjoint from every other rule's).
    pub keys: Vec<String>,
    /// Zenoh data messages bounded: `put`, `query`, `reply`.
    pub messages: &'static [&'static str],
    /// Largest payload + attachment let through (bytes, inclusive).
    pub bytes: usize,
    /// What the largest real message is, and the headroom.
    pub why: &'static str,
}

/// One minimum interval between a gateway's queries on some keys.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct QueryRate {
    /// Rule id.
    pub id: &'static str,
    /// Key expression covered.
    pub key: String,
    /// Most queries per second let through (Zenoh's `freq`).
    pub max_hz: f64,
    /// What a gateway really sends.
    pub why: &'static str,
}

/// Which side of the WAN a config is for: what the largest message it must carry is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The core router and its clients: also the authority's history replies and the offline
    /// re-render's leases and chunks.
    Core,
    /// The site router and the gateways: ticks, states, camera frames, claims, commands.
    Site,
}

impl Side {
    /// `transport/link/rx/max_message_size` (bytes): the largest limit this side's traffic
    /// needs, rounded up with room for Zenoh's framing.
    pub fn max_message_size(self) -> usize {
        match self {
            // The history reply (80 MiB) is the largest message of the core.
            Side::Core => 96 * MIB,
            // A camera frame (2 MiB) is the largest message that crosses to the site.
            Side::Site => 4 * MIB,
        }
    }
}

/// Every per-key size limit of session `keys`, disjoint, covering every data key of the
/// keyspace.
pub fn size_limits(keys: &Keys) -> Vec<SizeLimit> {
    // The authority's history is bounded in bytes of samples; each sample adds its key, schema
    // and tick (~80 B on ~1 KB samples), so a quarter more covers the reply.
    let history_reply = mate_mesh::History::DEFAULT_MAX_BYTES / 4 * 5;
    let small_queries = vec![
        keys.control_claim(),
        keys.control_leave(),
        keys.control_clock(),
        keys.control_scene(),
        keys.control_episode(),
    ];
    vec![
        SizeLimit {
            id: "size-tick",
            keys: vec![keys.tick()],
            messages: &["put"],
            bytes: 4 * KIB,
            why: "a Tick is ~60 B",
        },
        SizeLimit {
            id: "size-command",
            keys: vec![keys.robot_cmd_all()],
            messages: &["put"],
            bytes: 4 * KIB,
            why: "a Command is ~710 B (78 doubles, device id, 16-byte token), ~1.4 KB with an imposed state (kinematic replay); under 3x",
        },
        SizeLimit {
            id: "size-robot-state",
            keys: vec![keys.robot_state_all()],
            messages: &["put"],
            bytes: 64 * KIB,
            why: "a RobotState is ~1.5 KB (46-D state, pose, velocities, applied command)",
        },
        SizeLimit {
            id: "size-camera-frame",
            keys: vec![keys.camera_all()],
            messages: &["put"],
            bytes: 2 * MIB,
            why: "any 1280x480 4:2:0 JPEG fits 1,845,248 B (tjBufSize); frames are ~100 KB",
        },
        SizeLimit {
            id: "size-calibration",
            keys: vec![keys.calibration_all()],
            messages: &["put"],
            bytes: 64 * KIB,
            why: "a CameraCalibration is a few hundred bytes",
        },
        SizeLimit {
            id: "size-world",
            keys: vec![keys.world_state()],
            messages: &["put"],
            bytes: MIB,
            why: "a WorldState of 8 humanoids (bodies, joints, contacts) is tens of KB",
        },
        SizeLimit {
            id: "size-events",
            keys: vec![keys.world_events()],
            messages: &["put"],
            bytes: 64 * KIB,
            why: "an Event is under 1 KB",
        },
        SizeLimit {
            id: "size-recording",
            keys: vec![keys.recording_status(), keys.recording_closed_all()],
            messages: &["put"],
            bytes: MIB,
            why: "RecorderStatus keeps at most 64 refusal rows; EpisodeClosed lists its files",
        },
        SizeLimit {
            id: "size-manifest",
            keys: vec![keys.eais_manifest()],
            messages: &["put"],
            bytes: 16 * MIB,
            why: "a SamplingManifest grows with the dataset: ~1 MB at paper scale",
        },
        SizeLimit {
            id: "size-control-query",
            keys: small_queries
                .iter()
                .chain([&keys.control_history()])
                .cloned()
                .collect(),
            messages: &["query"],
            bytes: 64 * KIB,
            why: "claim, leave, clock, scene, episode and history requests are under 1 KB",
        },
        SizeLimit {
            id: "size-control-reply",
            keys: small_queries,
            messages: &["reply"],
            bytes: MIB,
            why: "a SceneDescription is the largest control reply, a few KB",
        },
        SizeLimit {
            id: "size-history-reply",
            keys: vec![keys.control_history()],
            messages: &["reply"],
            bytes: history_reply,
            why: "the authority's history holds at most History::DEFAULT_MAX_BYTES (64 MiB)",
        },
        SizeLimit {
            id: "size-lease-query",
            keys: vec![keys.render_lease_all()],
            messages: &["query"],
            bytes: 16 * MIB,
            why: "a lease carries one WorldState per frame: 30 frames of tens of KB",
        },
        SizeLimit {
            id: "size-lease-reply",
            keys: vec![keys.render_lease_all()],
            messages: &["reply"],
            bytes: 64 * MIB,
            why: "a chunk of 30 frames at the worst-case JPEG size is 55 MB",
        },
    ]
}

/// How often each gateway may query the authority, on the site router (ingress).
pub fn gateway_query_rates(keys: &Keys) -> Vec<QueryRate> {
    vec![
        QueryRate {
            id: "rate-claim",
            key: keys.control_claim(),
            max_hz: 10.0,
            why: "one claim at start, then one per rejoin, at least 1 s apart",
        },
        QueryRate {
            id: "rate-leave",
            key: keys.control_leave(),
            max_hz: 10.0,
            why: "one leave at the end",
        },
        QueryRate {
            id: "rate-scene",
            key: keys.control_scene(),
            max_hz: 10.0,
            why: "one scene query per start",
        },
        QueryRate {
            // Eight exchanges back to back at start (each waits for its reply: a round trip
            // through two routers, ≥ ~0.3 ms on one host), then four a second.
            id: "rate-clock",
            key: keys.control_clock(),
            max_hz: 10_000.0,
            why: "8 exchanges back to back at start (one round trip apart), then 4 per second",
        },
    ]
}

/// The `low_pass_filter` section: one filter per [`SizeLimit`], both flows, every link.
pub fn low_pass_filter(limits: &[SizeLimit]) -> Value {
    Value::Array(
        limits
            .iter()
            .map(|l| {
                json!({
                    "id": l.id,
                    "messages": l.messages,
                    "key_exprs": l.keys,
                    "size_limit": l.bytes,
                })
            })
            .collect(),
    )
}

/// The `downsampling` section: the gateways' queries, ingress only (where each gateway is its
/// own transport; the core router sees every gateway through the site router's one).
pub fn downsampling(rates: &[QueryRate]) -> Value {
    json!([{
        "id": "gateway-queries",
        "flows": ["ingress"],
        "messages": ["query"],
        "rules": rates
            .iter()
            .map(|r| json!({ "key_expr": r.key, "freq": r.max_hz }))
            .collect::<Vec<_>>(),
    }])
}

/// The limits of every session at once (`mate/v1/*/…`), for the plain configs of
/// `deploy/zenoh/`, which are not tied to one session.
pub fn size_limits_any_session() -> Vec<SizeLimit> {
    // The keyspace builds keys for one valid session id; the placeholder chunk is then widened
    // to `*`, which matches exactly one chunk, as a session id is.
    const PLACEHOLDER: &str = "any-session";
    let keys = Keys::new(PLACEHOLDER).expect("a valid session id");
    let from = format!("/{PLACEHOLDER}/");
    size_limits(&keys)
        .into_iter()
        .map(|mut l| {
            for key in &mut l.keys {
                *key = key.replacen(&from, "/*/", 1);
            }
            l
        })
        .collect()
}

/// The limits of `assignment`'s configs as a table, one line per rule (`mate acl
/// --print-limits`).
pub fn describe(assignment: &crate::Assignment) -> Result<String, mate_keyspace::KeyError> {
    let keys = &Keys::new(&assignment.session)?;
    let mut out = String::new();
    for side in [Side::Core, Side::Site] {
        out.push_str(&format!(
            "transport/link/rx/max_message_size {side:?}: {} B\n",
            side.max_message_size()
        ));
    }
    for l in size_limits(keys) {
        out.push_str(&format!(
            "{:<20} {:>10} B  {:<12} {}  ({})\n",
            l.id,
            l.bytes,
            l.messages.join(","),
            l.keys.join(" "),
            l.why
        ));
    }
    for r in gateway_query_rates(keys) {
        out.push_str(&format!(
            "{:<20} {:>8} Hz  query (site router, per gateway) {}  ({})\n",
            r.id, r.max_hz, r.key, r.why
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys() -> Keys {
        Keys::new("s").unwrap()
    }

    #[test]
    fn every_data_key_of_the_keyspace_has_exactly_one_size_limit_per_message() {
        // The smallest matching limit wins in Zenoh, so two rules on one key would silently cap
        // the larger: every concrete key the mesh uses must match exactly one rule per message.
        let k = keys();
        let limits = size_limits(&k);
        let concrete = [
            (k.tick(), "put"),
            (k.robot_cmd(3), "put"),
            (k.robot_state(3), "put"),
            (k.camera(3, "head_stereo").unwrap(), "put"),
            (k.camera_calibration(3, "head_stereo").unwrap(), "put"),
            (k.world_state(), "put"),
            (k.world_events(), "put"),
            (k.recording_status(), "put"),
            (k.recording_closed("ep-1").unwrap(), "put"),
            (k.eais_manifest(), "put"),
            (k.control_claim_robot(3), "query"),
            (k.control_claim_robot(3), "reply"),
            (k.control_leave_robot(3), "query"),
            (k.control_clock(), "query"),
            (k.control_clock(), "reply"),
            (k.control_scene(), "reply"),
            (k.control_episode(), "query"),
            (k.control_history(), "query"),
            (k.control_history(), "reply"),
            (k.render_lease("r-0").unwrap(), "query"),
            (k.render_lease("r-0").unwrap(), "reply"),
        ];
        for (key, message) in concrete {
            let matching: Vec<&str> = limits
                .iter()
                .filter(|l| l.messages.contains(&message))
                .filter(|l| l.keys.iter().any(|pattern| matches(pattern, &key)))
                .map(|l| l.id)
                .collect();
            assert_eq!(matching.len(), 1, "{message} on {key}: {matching:?}");
        }
    }

    /// `pattern` (only `*` wildcards, one chunk each) matches `key`.
    fn matches(pattern: &str, key: &str) -> bool {
        let (p, k): (Vec<&str>, Vec<&str>) =
            (pattern.split('/').collect(), key.split('/').collect());
        p.len() == k.len() && p.iter().zip(&k).all(|(p, k)| *p == "*" || p == k)
    }

    #[test]
    fn the_transport_bound_holds_the_largest_message_of_each_side() {
        let limits = size_limits(&keys());
        let largest = limits.iter().map(|l| l.bytes).max().unwrap();
        assert!(largest < Side::Core.max_message_size());
        let camera = limits.iter().find(|l| l.id == "size-camera-frame").unwrap();
        assert!(
            camera.bytes > WORST_CAMERA_JPEG_BYTES + 1024,
            "room for the CameraFrame fields"
        );
        assert!(camera.bytes < Side::Site.max_message_size());
        let chunk = limits.iter().find(|l| l.id == "size-lease-reply").unwrap();
        assert!(chunk.bytes > DEFAULT_CHUNK_FRAMES * WORST_CAMERA_JPEG_BYTES);
        // Zenoh's default, for the record: what every config lowered.
        assert_eq!(zenoh_default_max_message_size(), 1 << 30);
    }

    fn zenoh_default_max_message_size() -> usize {
        let config = zenoh::Config::default();
        let json = config
            .get_json("transport/link/rx/max_message_size")
            .expect("a known key");
        json.parse().expect("a number")
    }

    #[test]
    fn the_any_session_limits_differ_only_in_the_session_chunk() {
        let one = size_limits(&Keys::new("any-session").unwrap());
        let any = size_limits_any_session();
        assert_eq!(one.len(), any.len());
        for (a, b) in one.iter().zip(&any) {
            for (ka, kb) in a.keys.iter().zip(&b.keys) {
                assert_eq!(ka.replace("/any-session/", "/*/"), *kb);
                assert!(kb.starts_with("mate/v1/*/"));
            }
        }
    }
}
