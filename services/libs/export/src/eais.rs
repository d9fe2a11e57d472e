//! EAIS beside the dataset: the sampling manifest of the exported episodes (computed by
//! `mate_eais_worker`, frames = ticks) re-indexed to the dataset's frames. An exported
//! trajectory's frame `t` is tick `t`, so a window start `t` is dataset frame
//! `dataset_from_index + t`. The export has one frame fewer than the recording's ticks (the last
//! tick has no action), so a start whose window of `H` frames would reach past the trajectory's
//! end is dropped. `meta/eais.json` lists per trajectory its windows as
//! `[index, multiplicity, weight]`, for the EAIS plan and the uniform one, and the data files get
//! `eais.weight` / `eais.multiplicity` columns of the EAIS plan.

use crate::table::EaisColumns;
use mate_eais::{EpisodeEntry, Manifest};
use serde_json::{Value, json};

/// The manifest entry of `robot_position` (the robot's rank among the episode's robots, as the
/// EAIS worker orders them) in `episode`.
pub fn entry<'a>(
    m: &'a Manifest,
    episode: &str,
    robot_position: usize,
) -> Option<&'a EpisodeEntry> {
    m.episodes
        .iter()
        .find(|e| e.episode == episode && e.robot == robot_position)
}

/// The per-frame columns of a trajectory of `frames` frames, windows of `horizon` frames.
pub fn columns(entry: Option<&EpisodeEntry>, frames: usize, horizon: usize) -> EaisColumns {
    let mut c = EaisColumns {
        weight: vec![0.0; frames],
        multiplicity: vec![0; frames],
    };
    for w in entry.map(|e| e.windows.as_slice()).unwrap_or_default() {
        if w.t + horizon <= frames {
            c.weight[w.t] = w.w as f32;
            c.multiplicity[w.t] = i64::from(w.m);
        }
    }
    c
}

/// One trajectory's part of `meta/eais.json`.
pub fn trajectory_json(
    entry: Option<&EpisodeEntry>,
    episode_index: usize,
    from_index: usize,
    frames: usize,
    horizon: usize,
) -> Value {
    let windows: Vec<Value> = entry
        .map(|e| e.windows.as_slice())
        .unwrap_or_default()
        .iter()
        .filter(|w| w.t + horizon <= frames && w.m > 0)
        .map(|w| json!([from_index + w.t, w.m, w.w]))
        .collect();
    json!({
        "episode_index": episode_index,
        "dataset_from_index": from_index,
        "length": frames,
        "ess_fraction": entry.map_or(0.0, |e| e.ess_fraction),
        "windows": windows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_past_the_exported_frames_are_dropped() {
        let c = columns(None, 3, 2);
        assert_eq!(c.multiplicity, vec![0, 0, 0]);
        let j = trajectory_json(None, 2, 10, 3, 2);
        assert_eq!(j["dataset_from_index"], 10);
        assert_eq!(j["windows"], json!([]));
    }
}
