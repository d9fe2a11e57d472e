//! The manifest of spec §11 and its exact JSON layout.

use serde::de::Deserializer;
use serde::ser::{SerializeTuple, Serializer};
use serde::{Deserialize, Serialize};

use crate::params::Params;

/// The manifest layout version (spec §11 `"version": 1`).
pub const MANIFEST_VERSION: u32 = 1;

/// One sampling manifest for a dataset (spec §11).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Always [`MANIFEST_VERSION`].
    pub version: u32,
    /// The parameters the manifest was computed with.
    pub params: Params,
    /// The dataset-level activity scales of spec §2.
    pub scales: Scales,
    /// One entry per (episode, robot), in dataset order then robot order.
    pub episodes: Vec<EpisodeEntry>,
}

/// `Sv_g` and `Sd_g` (spec §2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Scales {
    /// `Sv_g`: 90th percentile of the positive step velocities.
    pub velocity: GroupScales,
    /// `Sd_g`: 90th percentile of the positive short displacements.
    pub displacement: GroupScales,
}

/// One value per state group.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GroupScales {
    /// Robot base (pooled over every robot).
    pub base: f64,
    /// Robot body joints (pooled over every robot).
    pub body: f64,
    /// Robot hand joints (pooled over every robot).
    pub hands: f64,
    /// Scene entities.
    pub scene: f64,
}

impl GroupScales {
    pub(crate) fn from_array(v: [f64; 4]) -> Self {
        GroupScales {
            base: v[0],
            body: v[1],
            hands: v[2],
            scene: v[3],
        }
    }
}

/// The plan of one robot of one episode (spec §10, §11).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeEntry {
    /// The episode id.
    pub episode: String,
    /// The robot's index in the episode.
    pub robot: usize,
    /// `T`, the episode's frame count.
    pub frames: usize,
    /// `N = T - H + 1` eligible starts (0 when `T < H`).
    pub eligible: usize,
    /// `K`, the number of candidates with `w > 0`.
    pub positive: usize,
    /// The budget `M = min(N, 8·K)` (spec §10.1). The multiplicities sum to `M` except when
    /// the main candidates cannot hold `M - Mr` units at 8 each (see [`crate::plan`]).
    pub draws: usize,
    /// The tempering exponent kept (spec §10.3).
    pub alpha: f64,
    /// `(Σm)^2 / (N·Σm^2)` of the final plan (after the coverage step); 0 for an empty plan.
    pub ess_fraction: f64,
    /// The robot's event list (spec §3), in frame order.
    pub events: Vec<Event>,
    /// Every candidate with `w > 0`, in order of `t` (spec §11).
    pub windows: Vec<Window>,
}

impl EpisodeEntry {
    /// Whether the ESS bar of spec §10.3 (0.20 by default) was met.
    pub fn ess_bar_met(&self, params: &Params) -> bool {
        self.ess_fraction >= params.ess_bar
    }

    /// `Σ m_t`, the draws actually planned.
    pub fn planned(&self) -> usize {
        self.windows.iter().map(|w| w.m as usize).sum()
    }
}

/// The kind of an automatic event (spec §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// Debounced contact goes 0 → 1 (priority 5).
    Acquisition,
    /// Debounced contact goes 1 → 0 (priority 4).
    Release,
    /// Scene-motion onset (priority 3).
    SceneOnset,
    /// Robot-motion onset (priority 2).
    RobotOnset,
    /// Dominant-group change (priority 1).
    GroupChange,
}

impl EventKind {
    /// The spec §3 priority: acquisition 5, release 4, scene onset 3, robot onset 2, group change 1.
    pub fn priority(self) -> u8 {
        match self {
            EventKind::Acquisition => 5,
            EventKind::Release => 4,
            EventKind::SceneOnset => 3,
            EventKind::RobotOnset => 2,
            EventKind::GroupChange => 1,
        }
    }

    /// Whether it is a contact event (acquisition or release).
    pub fn is_contact(self) -> bool {
        matches!(self, EventKind::Acquisition | EventKind::Release)
    }
}

/// One event, serialized as `[frame, "kind"]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Event {
    /// The frame of the event.
    pub frame: usize,
    /// Its kind.
    pub kind: EventKind,
}

impl Serialize for Event {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut tuple = serializer.serialize_tuple(2)?;
        tuple.serialize_element(&self.frame)?;
        tuple.serialize_element(&self.kind)?;
        tuple.end()
    }
}

impl<'de> Deserialize<'de> for Event {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let (frame, kind) = <(usize, EventKind)>::deserialize(deserializer)?;
        Ok(Event { frame, kind })
    }
}

/// The category of a window (spec §11), decided by the spec §9 case that gave its `w_int`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Category {
    /// Qualified acquisition transition (`w_int = 8`).
    Acquisition,
    /// Qualified release transition (`w_int = 6`).
    Release,
    /// Pre-contact lead (`w_int = 3`).
    Lead,
    /// Qualified generic transition (`w_int = 1.25`).
    Transition,
    /// Continuous progress (`w_int = 1`, `b_cont > 0`).
    Progress,
    /// Resume context (`w_int = 1`, `U = 1`).
    Resume,
    /// Every window of the uniform ablation (not one of the spec's six: the uniform manifest
    /// gives every eligible start the same weight 1 and multiplicity 1).
    Uniform,
}

/// One candidate window, serialized as `[t, m, w, "category"]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// The start frame `t`.
    pub t: usize,
    /// The multiplicity `m_t` in `0..=8`.
    pub m: u32,
    /// The weight `w_t` (spec §9).
    pub w: f64,
    /// Why it has that weight.
    pub category: Category,
}

impl Serialize for Window {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut tuple = serializer.serialize_tuple(4)?;
        tuple.serialize_element(&self.t)?;
        tuple.serialize_element(&self.m)?;
        tuple.serialize_element(&self.w)?;
        tuple.serialize_element(&self.category)?;
        tuple.end()
    }
}

impl<'de> Deserialize<'de> for Window {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let (t, m, w, category) = <(usize, u32, f64, Category)>::deserialize(deserializer)?;
        Ok(Window { t, m, w, category })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn windows_and_events_are_json_arrays() {
        let entry = EpisodeEntry {
            episode: "ep".into(),
            robot: 1,
            frames: 100,
            eligible: 61,
            positive: 1,
            draws: 8,
            alpha: 1.0,
            ess_fraction: 0.125,
            events: vec![Event {
                frame: 12,
                kind: EventKind::SceneOnset,
            }],
            windows: vec![Window {
                t: 3,
                m: 8,
                w: 0.123456789,
                category: Category::Lead,
            }],
        };
        let json = serde_json::to_string(&entry).unwrap();
        assert_eq!(
            json,
            r#"{"episode":"ep","robot":1,"frames":100,"eligible":61,"positive":1,"draws":8,"alpha":1.0,"ess_fraction":0.125,"events":[[12,"scene_onset"]],"windows":[[3,8,0.123456789,"lead"]]}"#
        );
        let back: EpisodeEntry = serde_json::from_str(&json).unwrap();
        assert_eq!(back, entry);
    }
}
