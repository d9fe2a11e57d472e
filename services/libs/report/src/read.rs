//! Recorded files → [`EpisodeView`]s: the tick data through `mate_export::episode` (files of one
//! episode id merged, the episode checked complete), the events of `/world/events` in one more
//! pass over each file behind `mate_recorder::mcap_guard` (files are hostile input: a record
//! unsafe to parse ends the pass), the scene's static geometry and stage roles through
//! `mate-scene`, and the EAIS plan from `manifest.json` beside the episode.

use crate::model::{
    CommandStatsView, Eais, EaisRobot, EpisodeView, Footprint, Mark, RobotView, Span, StageMark,
    Status, outcome_name, runs,
};
use mate_export::episode::Episode;
use mate_proto::v1;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The events of one file's `/world/events` channel (schema `mate.v1.Event`), in file order, read
/// up to the first record unsafe to parse or damaged.
pub fn read_events(path: &Path) -> Result<Vec<v1::Event>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    mate_recorder::mcap_guard::guarded(&bytes, |checked| {
        let mut events = Vec::new();
        let Ok(stream) = mcap::MessageStream::new_with_options(
            checked.prefix,
            enumset::enum_set!(mcap::read::Options::IgnoreEndMagic),
        ) else {
            return events;
        };
        for message in stream {
            let Ok(message) = message else { break };
            let schema = message.channel.schema.as_ref().map(|s| s.name.as_str());
            if schema != Some("mate.v1.Event") {
                continue;
            }
            if let Ok(event) = mate_codec::decode_untagged::<v1::Event>(&message.data) {
                events.push(event);
            }
        }
        events
    })
    .map_err(|reason| format!("{}: the MCAP reader failed: {reason}", path.display()))
}

/// The events of every file of an episode, each once (a resumed file repeats what the
/// authority's history still held), in tick order.
fn episode_events(files: &[PathBuf]) -> (Vec<v1::Event>, Vec<String>) {
    let mut seen = BTreeSet::new();
    let mut events = Vec::new();
    let mut problems = Vec::new();
    for file in files {
        match read_events(file) {
            Ok(list) => {
                for e in list {
                    if seen.insert(mate_codec::encode(&e)) {
                        events.push(e);
                    }
                }
            }
            Err(reason) => problems.push(reason),
        }
    }
    events.sort_by_key(|e| e.tick);
    (events, problems)
}

/// Whether `task` is a scene name (never a path: a recording is hostile input).
fn is_scene_name(task: &str) -> bool {
    !task.is_empty()
        && task.len() <= 64
        && !task.ends_with(".toml")
        && !task.starts_with('.')
        && task
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'))
}

/// Robot `r` of link name `robot{r}/{link}`.
fn robot_of(body: &str) -> Option<u32> {
    body.strip_prefix("robot")?.split_once('/')?.0.parse().ok()
}

/// The label of the other body of a contact of robot `r`'s link: the object's name, or
/// `robot{k}` for another robot's link.
fn other_body(r: u32, a: &str, b: &str) -> Option<String> {
    let other = match (robot_of(a), robot_of(b)) {
        (Some(ra), _) if ra == r => b,
        (_, Some(rb)) if rb == r => a,
        _ => return None,
    };
    Some(match robot_of(other) {
        Some(k) if k == r => "self".to_owned(),
        Some(k) => format!("robot{k}"),
        None => other.to_owned(),
    })
}

fn base_xy(state: &v1::RobotState) -> (f64, f64) {
    state
        .world_from_base
        .as_ref()
        .and_then(|p| p.position_m.as_ref())
        .map_or((f64::NAN, f64::NAN), |p| (p.x, p.y))
}

/// The EAIS part: the entries of `episode_id` in `manifest`, if the file exists.
pub fn eais_of(manifest: &Path, episode_id: &str) -> Eais {
    let path = manifest.display().to_string();
    let text = match std::fs::read_to_string(manifest) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Eais::NoManifest,
        Err(e) => {
            return Eais::Unreadable {
                path,
                reason: e.to_string(),
            };
        }
    };
    let parsed: mate_eais::Manifest = match serde_json::from_str(&text) {
        Ok(m) => m,
        Err(e) => {
            return Eais::Unreadable {
                path,
                reason: e.to_string(),
            };
        }
    };
    let robots: Vec<EaisRobot> = parsed
        .episodes
        .iter()
        .filter(|e| e.episode == episode_id)
        .map(|e| EaisRobot {
            robot: e.robot,
            frames: e.frames,
            eligible: e.eligible,
            planned: e.planned(),
            ess_fraction: e.ess_fraction,
            windows: e
                .windows
                .iter()
                .map(|w| (w.t, w.m, w.w, category_name(w.category).to_owned()))
                .collect(),
            events: e
                .events
                .iter()
                .map(|ev| (ev.frame, event_kind_name(ev.kind).to_owned()))
                .collect(),
        })
        .collect();
    if robots.is_empty() {
        return Eais::NotInManifest { path };
    }
    Eais::Plan {
        path,
        horizon: parsed.params.horizon,
        robots,
    }
}

fn category_name(c: mate_eais::Category) -> &'static str {
    use mate_eais::Category as C;
    match c {
        C::Acquisition => "acquisition",
        C::Release => "release",
        C::Lead => "lead",
        C::Transition => "transition",
        C::Progress => "progress",
        C::Resume => "resume",
        C::Uniform => "uniform",
    }
}

fn event_kind_name(k: mate_eais::EventKind) -> &'static str {
    use mate_eais::EventKind as K;
    match k {
        K::Acquisition => "acquisition",
        K::Release => "release",
        K::SceneOnset => "scene_onset",
        K::RobotOnset => "robot_onset",
        K::GroupChange => "group_change",
    }
}

/// The view of one episode read by `mate_export::episode`; `manifest` is the EAIS manifest to
/// look the episode up in (`manifest.json` beside its first file when `None`).
pub fn view_of(episode: &Episode, manifest: Option<&Path>) -> EpisodeView {
    let (events, problems) = episode_events(&episode.files);
    let started = events.iter().find_map(|e| match &e.kind {
        Some(v1::event::Kind::EpisodeStarted(s)) => Some(s.clone()),
        _ => None,
    });
    let ended = events.iter().rev().find_map(|e| match &e.kind {
        Some(v1::event::Kind::EpisodeEnded(x)) => Some(x.clone()),
        _ => None,
    });
    let ticks = episode.ticks() as u64;

    // The scene of the task, for footprints and which role each stage is tested on.
    let (scene, mut scene_note) = if is_scene_name(&episode.task) {
        match mate_scene::load_scene(&episode.task) {
            Ok(scene) => {
                let recorded = started.as_ref().map(|s| s.scene_sha256.as_str());
                let note = match recorded {
                    Some(sha) if !sha.is_empty() && sha != mate_scene::scene_sha256(&scene) => {
                        Some(format!(
                            "sim-scenes/{}.toml differs from the recorded scene (SHA-256 {}): footprints and stage roles are the file's",
                            episode.task,
                            &sha[..sha.len().min(12)]
                        ))
                    }
                    _ => None,
                };
                (Some(scene), note)
            }
            Err(e) => (
                None,
                Some(format!("scene `{}` not found: {e}", episode.task)),
            ),
        }
    } else {
        (None, Some("the task is not a scene name".into()))
    };
    if !problems.is_empty() {
        let joined = problems.join("; ");
        scene_note = Some(match scene_note {
            Some(n) => format!("{n}; events: {joined}"),
            None => format!("events: {joined}"),
        });
    }
    let stage_plan: Vec<(String, Option<String>)> = scene
        .as_ref()
        .map(|s| {
            s.stages
                .iter()
                .map(|st| (st.name.clone(), st.role.clone()))
                .collect()
        })
        .unwrap_or_default();
    let footprints: Vec<Footprint> = scene
        .as_ref()
        .map(|s| {
            s.statics
                .iter()
                .map(|b| Footprint {
                    name: b.name.clone(),
                    center_m: (b.center_m[0], b.center_m[1]),
                    half_m: (b.half_extents_m[0], b.half_extents_m[1]),
                })
                .collect()
        })
        .unwrap_or_default();

    // Stages: the StageReached events; a recording without any has them from the rises of
    // `WorldState.stage`, with the scene's names.
    let role_of_stage = |name: &str, index: u32| -> Option<String> {
        stage_plan
            .iter()
            .find(|(n, _)| n == name)
            .or_else(|| stage_plan.get((index as usize).wrapping_sub(1)))
            .and_then(|(_, r)| r.clone())
    };
    let mut stages: Vec<StageMark> = events
        .iter()
        .filter_map(|e| match &e.kind {
            Some(v1::event::Kind::Stage(s)) => Some(StageMark {
                tick: e.tick,
                index: s.stage,
                name: s.name.clone(),
                // The event names its role; recordings from before it did take the scene's.
                role: if s.role.is_empty() {
                    role_of_stage(&s.name, s.stage)
                } else {
                    Some(s.role.clone())
                },
            }),
            _ => None,
        })
        .collect();
    let mut reached = 0u32;
    // Only a recording without any stage event: stages per role are reached independently, so
    // the world's stage count cannot say which stage of which role a rise was.
    let worlds_without_events = if stages.is_empty() {
        &episode.worlds[..]
    } else {
        &[]
    };
    for w in worlds_without_events {
        if w.stage > reached {
            for index in reached + 1..=w.stage {
                if !stages.iter().any(|s| s.index == index) {
                    let name = stage_plan
                        .get(index as usize - 1)
                        .map_or_else(|| format!("stage {index}"), |(n, _)| n.clone());
                    stages.push(StageMark {
                        tick: w.tick,
                        index,
                        role: role_of_stage(&name, index),
                        name,
                    });
                }
            }
            reached = w.stage;
        }
    }
    stages.sort_by_key(|s| (s.tick, s.index));

    let mut robots = Vec::new();
    for (&r, states) in &episode.states {
        let assignment = started
            .as_ref()
            .and_then(|s| s.robots.iter().find(|a| a.robot_index == r));
        let status: Vec<Status> = states
            .iter()
            .map(|s| Status::from_wire(s.command_status))
            .collect();
        let age_ms: Vec<f64> = states
            .iter()
            .zip(&status)
            .map(|(s, st)| match st {
                Status::Fresh | Status::Late | Status::Held if s.command_age_nanos != 0 => {
                    s.command_age_nanos as f64 / 1e6
                }
                _ => f64::NAN,
            })
            .collect();
        let mut floor_contact_ticks = 0;
        let per_tick_contacts: Vec<BTreeSet<String>> = episode
            .worlds
            .iter()
            .map(|w| {
                let mut others = BTreeSet::new();
                let mut floor = false;
                for c in &w.contacts {
                    match other_body(r, &c.body_a, &c.body_b) {
                        Some(o) if o == "floor" => floor = true,
                        Some(o) => {
                            others.insert(o);
                        }
                        None => {}
                    }
                }
                floor_contact_ticks += u64::from(floor);
                others
            })
            .collect();
        let all_others: BTreeSet<String> = per_tick_contacts.iter().flatten().cloned().collect();
        let contacts: BTreeMap<String, Vec<Span>> = all_others
            .into_iter()
            .map(|o| {
                let spans = runs(
                    per_tick_contacts
                        .iter()
                        .map(|set| set.contains(&o).then_some(())),
                    |_| o.clone(),
                )
                .into_iter()
                .map(|(_, s)| s)
                .collect();
                (o, spans)
            })
            .collect();
        let mut grasps: BTreeMap<String, Vec<Span>> = BTreeMap::new();
        for hand in ["left", "right"] {
            let held = runs(
                episode.worlds.iter().map(|w| {
                    w.grasps
                        .iter()
                        .find(|g| g.robot_index == r && g.hand == hand)
                        .map(|g| g.body.clone())
                }),
                Clone::clone,
            );
            if !held.is_empty() {
                grasps.insert(hand.to_owned(), held.into_iter().map(|(_, s)| s).collect());
            }
        }
        let marks: Vec<Mark> = events
            .iter()
            .filter_map(|e| {
                let (kind, text) = match &e.kind {
                    Some(v1::event::Kind::Contact(c)) if c.robot_index == Some(r) => {
                        if c.body_a == "floor" || c.body_b == "floor" {
                            return None;
                        }
                        let sign = if c.acquired { "+" } else { "-" };
                        (
                            format!("contact{sign}"),
                            format!(
                                "{} {} ↔ {}",
                                if c.acquired { "contact" } else { "release" },
                                c.body_a,
                                c.body_b
                            ),
                        )
                    }
                    Some(v1::event::Kind::Grasp(g)) if g.robot_index == r => (
                        format!("grasp{}", if g.attached { "+" } else { "-" }),
                        format!(
                            "{} hand {} {}",
                            g.hand,
                            if g.attached { "grasps" } else { "releases" },
                            g.body
                        ),
                    ),
                    Some(v1::event::Kind::SafeHold(h)) if h.robot_index == r => (
                        format!("safe_hold{}", if h.entered { "+" } else { "-" }),
                        format!(
                            "safe hold {}: {}",
                            if h.entered { "entered" } else { "left" },
                            h.reason
                        ),
                    ),
                    Some(v1::event::Kind::Fell(f)) if f.robot_index == r => {
                        ("fell".to_owned(), format!("fell: {}", f.reason))
                    }
                    _ => return None,
                };
                Some(Mark {
                    tick: e.tick,
                    kind,
                    text,
                })
            })
            .collect();
        robots.push(RobotView {
            index: r,
            role: episode.roles.get(&r).cloned().unwrap_or_default(),
            device: assignment.map(|a| a.device_id.clone()).unwrap_or_default(),
            age_ms,
            status,
            contacts,
            grasps,
            marks,
            path_m: states.iter().map(base_xy).collect(),
            floor_contact_ticks,
            stats: ended
                .as_ref()
                .and_then(|e| e.command_stats.get(r as usize))
                .map(CommandStatsView::from),
        });
    }
    let marks: Vec<Mark> = events
        .iter()
        .filter_map(|e| match &e.kind {
            Some(v1::event::Kind::Dropped(d)) => Some(Mark {
                tick: e.tick,
                kind: "dropped".into(),
                text: format!("{} dropped", d.object),
            }),
            _ => None,
        })
        .collect();
    let mut object_paths_m: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    for w in &episode.worlds {
        for b in &w.bodies {
            if b.kind == v1::BodyKind::Object as i32 || b.kind == v1::BodyKind::Articulated as i32 {
                let xy = b
                    .world_from_body
                    .as_ref()
                    .and_then(|p| p.position_m.as_ref())
                    .map_or((f64::NAN, f64::NAN), |p| (p.x, p.y));
                object_paths_m.entry(b.name.clone()).or_default().push(xy);
            }
        }
    }
    let manifest_path = manifest.map(Path::to_path_buf).unwrap_or_else(|| {
        episode
            .files
            .first()
            .and_then(|f| f.parent())
            .unwrap_or_else(|| Path::new("."))
            .join("manifest.json")
    });
    let wall_secs = match (&started, &ended) {
        (Some(s), Some(e)) if s.start_wall_nanos > 0 && e.end_wall_nanos >= s.start_wall_nanos => {
            Some((e.end_wall_nanos - s.start_wall_nanos) as f64 / 1e9)
        }
        _ => None,
    };
    EpisodeView {
        episode_id: episode.episode_id.clone(),
        files: episode
            .files
            .iter()
            .map(|f| f.display().to_string())
            .collect(),
        task: episode.task.clone(),
        seed: started.as_ref().map(|s| s.seed),
        mode: started
            .as_ref()
            .map_or("unknown", |s| {
                mate_proto::domain::Pacing::from_wire(s.mode).name()
            })
            .to_owned(),
        outcome: outcome_name(episode.outcome).to_owned(),
        reason: ended.as_ref().map(|e| e.reason.clone()).unwrap_or_default(),
        ticks,
        planned_ticks: started.as_ref().map_or(0, |s| s.planned_ticks),
        period_nanos: episode.period_nanos,
        wall_secs,
        start_wall_nanos: started
            .as_ref()
            .map(|s| s.start_wall_nanos)
            .filter(|n| *n > 0),
        collection_secs: ended
            .as_ref()
            .map(|e| e.collection_nanos)
            .filter(|n| *n > 0)
            .map(|n| n as f64 / 1e9),
        robots,
        stage_plan,
        stages,
        marks,
        footprints,
        object_paths_m,
        scene_note,
        eais: eais_of(&manifest_path, &episode.episode_id),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contacts_are_attributed_to_the_robot_whose_link_touches() {
        assert_eq!(
            other_body(0, "bottle", "robot0/right_palm"),
            Some("bottle".into())
        );
        assert_eq!(
            other_body(1, "robot0/left_palm", "robot1/right_palm"),
            Some("robot0".into())
        );
        assert_eq!(other_body(1, "bottle", "robot0/right_palm"), None);
        assert_eq!(
            other_body(0, "floor", "robot0/left_ankle"),
            Some("floor".into())
        );
        assert_eq!(robot_of("robotx/a"), None);
    }

    #[test]
    fn a_task_from_a_file_is_a_scene_name_or_nothing() {
        assert!(is_scene_name("bottle-handoff"));
        assert!(!is_scene_name("../etc/passwd"));
        assert!(!is_scene_name("/tmp/x.toml"));
        assert!(!is_scene_name("x.toml"));
        assert!(!is_scene_name(""));
    }

    #[test]
    fn a_missing_manifest_says_so() {
        let path = std::env::temp_dir().join(format!(
            "mate-report-no-manifest-{}/manifest.json",
            std::process::id()
        ));
        assert!(matches!(eais_of(&path, "ep"), Eais::NoManifest));
    }
}
