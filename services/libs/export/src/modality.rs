//! GR00T's `meta/modality.json`: which slices of `observation.state` and `action` are which
//! joint groups (start inclusive, end exclusive, from `mate_proto::layout`), which video keys
//! the model sees, and where the language annotation is.

use mate_proto::layout;
use serde_json::{Value, json};
use std::ops::Range;

fn slice(r: Range<usize>, key: &str) -> Value {
    json!({"start": r.start, "end": r.end, "original_key": key, "absolute": true, "dtype": "float32"})
}

/// The state groups in `layout` order: (GR00T sub-key, range in the 46-D state).
pub fn state_groups() -> Vec<(&'static str, Range<usize>)> {
    vec![
        ("left_leg", layout::STATE_LEFT_LEG),
        ("right_leg", layout::STATE_RIGHT_LEG),
        ("waist", layout::STATE_WAIST),
        ("left_arm", layout::STATE_LEFT_ARM),
        ("right_arm", layout::STATE_RIGHT_ARM),
        ("left_hand", layout::STATE_LEFT_HAND),
        ("right_hand", layout::STATE_RIGHT_HAND),
        ("projected_gravity", layout::STATE_PROJECTED_GRAVITY),
    ]
}

/// The action groups: the 64-D whole-body motion command and the two 7-D hands.
pub fn action_groups() -> Vec<(&'static str, Range<usize>)> {
    vec![
        ("body_command", 0..layout::MOTION_DIM),
        ("left_hand", layout::ACTION_LEFT_HAND),
        ("right_hand", layout::ACTION_RIGHT_HAND),
    ]
}

/// `meta/modality.json` for the given video keys (`observation.images.{name}`).
pub fn modality_json(video_keys: &[String]) -> Value {
    let state: serde_json::Map<String, Value> = state_groups()
        .into_iter()
        .map(|(k, r)| (k.to_owned(), slice(r, "observation.state")))
        .collect();
    let action: serde_json::Map<String, Value> = action_groups()
        .into_iter()
        .map(|(k, r)| (k.to_owned(), slice(r, "action")))
        .collect();
    let video: serde_json::Map<String, Value> = video_keys
        .iter()
        .map(|k| {
            let short = k.strip_prefix("observation.images.").unwrap_or(k);
            (short.to_owned(), json!({"original_key": k}))
        })
        .collect();
    json!({
        "state": state,
        "action": action,
        "video": video,
        "annotation": {"human.task_description": {"original_key": "task_index"}},
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn groups_tile_state_and_action_in_layout_order() {
        let mut next = 0;
        for (_, r) in state_groups() {
            assert_eq!(r.start, next);
            next = r.end;
        }
        assert_eq!(next, layout::STATE_DIM);
        let mut next = 0;
        for (_, r) in action_groups() {
            assert_eq!(r.start, next);
            next = r.end;
        }
        assert_eq!(next, layout::ACTION_DIM);
        let m = modality_json(&["observation.images.ego_left".into()]);
        assert_eq!(m["state"]["waist"]["start"], 12);
        assert_eq!(m["action"]["left_hand"]["end"], 71);
        assert_eq!(
            m["video"]["ego_left"]["original_key"],
            "observation.images.ego_left"
        );
    }
}
