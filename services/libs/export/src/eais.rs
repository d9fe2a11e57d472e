//! EAIS beside the dataset: the sampling manifest of the exported episodes (computed by
//! `mate_eais_worker`, frames = ticks) re-indexed to the dataset's frames. An exported
//! trajectory's frame `t` is tick `t`, so a window start `t` is dataset frame
//! `dataset_from_index + t`. The export has one frame fewer than the recording's ticks (the last
//! tick has no action), so a start whose window of `H` frames would reach past the trajectory's
//! end is dropped. `meta/eais.json` lists per trajectory its windows as
//! `[index, multiplicity, weight]`, for the EAIS plan and the uniform one, and the data files get
//! `eais.weight` / `eais.multiplicity` columns of the EAIS plan.
//!
//! At a frame stride `k` > 1 (a dataset fps below the tick rate) the plan's window starts are
//! ticks, of which only every `k`-th is a frame: a start at tick `t` is pooled into frame
//! `t / k` (multiplicities and weights add up, so an epoch draws as many windows as the plan
//! says) and a window of `H` ticks is `ceil(H / k)` frames.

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

/// Per frame, (multiplicity, weight) of the starts pooled into it, for the windows that fit.
fn pooled(
    entry: Option<&EpisodeEntry>,
    frames: usize,
    horizon: usize,
    stride: usize,
) -> Vec<(u64, f64)> {
    let stride = stride.max(1);
    let horizon_frames = horizon.div_ceil(stride);
    let mut out = vec![(0u64, 0.0f64); frames];
    for w in entry.map(|e| e.windows.as_slice()).unwrap_or_default() {
        let frame = w.t / stride;
        if frame + horizon_frames <= frames {
            out[frame].0 += u64::from(w.m);
            out[frame].1 += w.w;
        }
    }
    out
}

/// The per-frame columns of a trajectory of `frames` frames at one frame per `stride` ticks,
/// windows of `horizon` ticks.
pub fn columns(
    entry: Option<&EpisodeEntry>,
    frames: usize,
    horizon: usize,
    stride: usize,
) -> EaisColumns {
    let p = pooled(entry, frames, horizon, stride);
    EaisColumns {
        weight: p.iter().map(|(_, w)| *w as f32).collect(),
        multiplicity: p.iter().map(|(m, _)| *m as i64).collect(),
    }
}

/// One trajectory's part of `meta/eais.json`.
pub fn trajectory_json(
    entry: Option<&EpisodeEntry>,
    episode_index: usize,
    from_index: usize,
    frames: usize,
    horizon: usize,
    stride: usize,
) -> Value {
    let windows: Vec<Value> = pooled(entry, frames, horizon, stride)
        .into_iter()
        .enumerate()
        .filter(|(_, (m, _))| *m > 0)
        .map(|(t, (m, w))| json!([from_index + t, m, w]))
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
        let c = columns(None, 3, 2, 1);
        assert_eq!(c.multiplicity, vec![0, 0, 0]);
        let j = trajectory_json(None, 2, 10, 3, 2, 1);
        assert_eq!(j["dataset_from_index"], 10);
        assert_eq!(j["windows"], json!([]));
    }
}
