//! The Foxglove layout shipped in the repository (`deploy/foxglove/mate-layout.json`) is
//! Foxglove's layout format (`configById`, a mosaic `layout` of panel ids `Type!id`), and every
//! topic it names is one a recording and the live bridge have: the derived Foxglove channels of
//! [`mate_foxglove_bridge::view`] for robots 0 and 1 and the renderer's `head_stereo` camera, and
//! `mate.v1` recording topics whose plotted field is in the mesh's schema.

use mate_foxglove_bridge::view;
use serde_json::Value;
use std::collections::BTreeSet;

const LAYOUT: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../deploy/foxglove/mate-layout.json"
);

fn leaves(node: &Value, out: &mut Vec<String>) {
    match node {
        Value::String(id) => out.push(id.clone()),
        Value::Object(split) => {
            assert!(
                matches!(split["direction"].as_str(), Some("row" | "column")),
                "{split:?}"
            );
            leaves(&split["first"], out);
            leaves(&split["second"], out);
        }
        other => panic!("not a mosaic node: {other}"),
    }
}

fn derived_topics() -> BTreeSet<String> {
    let mut topics = BTreeSet::from([view::SCENE_TOPIC.to_owned(), view::TF_TOPIC.to_owned()]);
    for r in 0..2 {
        topics.insert(view::links_topic(r));
        topics.insert(view::robot_tf_topic(r));
        topics.insert(view::camera_topic(r, "head_stereo"));
        topics.insert(view::calibration_topic(r, "head_stereo"));
    }
    topics
}

#[test]
fn the_shipped_layout_names_only_channels_a_recording_has() {
    let text = std::fs::read_to_string(LAYOUT).expect("deploy/foxglove/mate-layout.json");
    let layout: Value = serde_json::from_str(&text).expect("JSON");
    let config = layout["configById"].as_object().expect("configById");
    let mut ids = Vec::new();
    leaves(&layout["layout"], &mut ids);
    let in_mosaic: BTreeSet<&str> = ids.iter().map(String::as_str).collect();
    let configured: BTreeSet<&str> = config.keys().map(String::as_str).collect();
    assert_eq!(
        in_mosaic, configured,
        "every panel placed once and configured"
    );
    let kinds: BTreeSet<&str> = ids.iter().filter_map(|id| id.split('!').next()).collect();
    assert_eq!(kinds, BTreeSet::from(["3D", "Image", "Plot"]));

    let derived = derived_topics();
    let mut images = 0;
    let mut plotted = BTreeSet::new();
    for (id, panel) in config {
        match id.split('!').next() {
            Some("3D") => {
                for topic in panel["topics"].as_object().expect("topics").keys() {
                    assert!(derived.contains(topic), "3-D topic {topic}");
                }
            }
            Some("Image") => {
                let mode = &panel["imageMode"];
                for field in ["imageTopic", "calibrationTopic"] {
                    let topic = mode[field].as_str().expect(field);
                    assert!(derived.contains(topic), "{field} {topic}");
                }
                images += 1;
            }
            Some("Plot") => {
                for path in panel["paths"].as_array().expect("paths") {
                    let value = path["value"].as_str().expect("path");
                    let (topic, field) = value.split_once('.').expect("topic.field");
                    let key = mate_keyspace::parse_topic(topic)
                        .unwrap_or_else(|| panic!("{topic} is not a recording topic"));
                    assert!(key.schema().is_some(), "{topic}");
                    // The field is declared in the mesh's schema (names are in the descriptors).
                    let set = mate_proto::FILE_DESCRIPTOR_SET;
                    assert!(
                        set.windows(field.len()).any(|w| w == field.as_bytes()),
                        "{field} is not a mate.v1 field"
                    );
                    plotted.insert(field.to_owned());
                }
            }
            other => panic!("unexpected panel {other:?}"),
        }
    }
    assert_eq!(images, 2, "both ego cameras");
    assert!(plotted.contains("command_age_nanos") && plotted.contains("stage"));
}
