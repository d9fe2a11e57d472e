//! Execution-Aligned Interaction Sampling (EAIS) for MATE joint episodes.
//!
//! This crate turns the recorded per-frame signals of a dataset of joint episodes (robot base,
//! body and hand joints, contacts, and the scene's dynamic entities) into the sampling manifest
//! of `specs/eais.md`: for every robot of every episode it detects the automatic events, scores
//! every candidate training window by task progress and interaction importance, and converts the
//! scores into a capped integer plan of multiplicities. The spec is the contract; every formula
//! names its section ("spec §6"). Reading MCAP recordings and the command line live elsewhere:
//! callers hand in [`EpisodeSignals`] (or a loader of them, see [`compute_manifest_streaming`])
//! and get a [`Manifest`] that serializes to the JSON layout of spec §11.
//!
//! The computation has two passes: the dataset-level activity scales (spec §2) need every frame
//! of every episode, then each episode is scored and planned on its own. The streaming form
//! loads each episode twice instead of holding the dataset in memory.
//!
//! # Interpretations where the spec is silent
//! Each is also documented where it is implemented; the Python reference
//! (`tests/eais_reference/eais_ref.py`) makes the same choices.
//! - §1: the base yaw is unwrapped with numpy's `unwrap` rule; an empty `scene` vector means
//!   "no scene variable"; an episode without frames is an error.
//! - §2: with `T = 1`, `v_g(0) = 0`; a group without variables has `v = d = 0` (its scales are
//!   1.0 and it is never active); the scene group enters the scale pools once per episode.
//! - §3: "at least 25 frames since" is `t - t_last >= 25`; a group change needs `a_i >= 0.40`
//!   *and* a constant `dom_i` on every frame of `t..t+2` (inside the episode) and compares with
//!   `dom_i` at the latest earlier frame with `a_i >= 0.40` (so a one-frame switch of the
//!   dominant group reports the switch back); the suppression tests every event against the
//!   merged list, so removals do not cascade.
//! - §7: only the event chosen for a window (highest priority, ties earliest) decides its
//!   transition, even when a lower-priority aligned event would qualify.
//! - §10: the α schedule is `(20-k)/20`; the capped allocation re-spreads each round's excess
//!   as `excess·u/Σu_uncapped`; when the main part cannot hold `M - Mr` at 8 each, the surplus
//!   is not placed and the plan sums to less than `draws = M` (see [`plan`]); an empty plan has
//!   ESS 0 and keeps `α = 0`; the reported ESS fraction is that of the final plan (after the
//!   coverage step); a coverage donor is any unprotected candidate, resume ones included.
//! - §11: the manifest keys are exactly the spec's, so "whether the bar was met" is
//!   [`EpisodeEntry::ess_bar_met`]; the uniform ablation is described at [`uniform_manifest`].

mod activity;
pub mod bench;
mod events;
mod manifest;
mod numeric;
mod params;
mod pipeline;
pub mod plan;
mod reference;
mod scales;
mod score;
mod signals;
pub mod synthetic;

pub use manifest::{
    Category, EpisodeEntry, Event, EventKind, GroupScales, MANIFEST_VERSION, Manifest, Scales,
    Window,
};
pub use numeric::{percentile, round_half_even, unwrap_angles};
pub use params::Params;
pub use pipeline::{
    compute_manifest, compute_manifest_streaming, compute_manifest_streaming_threads,
    uniform_manifest, uniform_manifest_streaming,
};
pub use reference::{Comparison, compare_manifests, signals_to_reference_json};
pub use signals::{EpisodeSignals, RobotSignals};

/// Why a manifest cannot be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EaisError {
    /// An episode without any frame (spec §1 needs at least one).
    #[error("episode `{episode}` has no frames")]
    EmptyEpisode {
        /// The episode id.
        episode: String,
    },
    /// A signal of an episode does not have the episode's frame count.
    #[error("episode `{episode}`: {signal} has {found} frames, expected {expected}")]
    FrameCountMismatch {
        /// The episode id.
        episode: String,
        /// Which signal, e.g. `robot 1 body`.
        signal: String,
        /// The frame count of the episode (its first signal).
        expected: usize,
        /// The frame count of this signal.
        found: usize,
    },
    /// The scene rows of an episode do not all have the same number of variables.
    #[error("episode `{episode}`: scene frame {frame} has {found} variables, expected {expected}")]
    SceneWidthMismatch {
        /// The episode id.
        episode: String,
        /// The first frame whose width differs from frame 0.
        frame: usize,
        /// The width of frame 0.
        expected: usize,
        /// The width of this frame.
        found: usize,
    },
    /// A NaN or infinite value in a signal.
    #[error(
        "episode `{episode}`: {signal} frame {frame} variable {variable} is not finite ({value})"
    )]
    NonFinite {
        /// The episode id.
        episode: String,
        /// Which signal, e.g. `robot 0 hands`.
        signal: String,
        /// The frame.
        frame: usize,
        /// The variable index inside the signal's group.
        variable: usize,
        /// The offending value.
        value: f64,
    },
    /// A parameter set that the algorithm cannot run with.
    #[error("invalid EAIS parameters: {0}")]
    InvalidParams(String),
    /// A streaming loader returned a different episode in the second pass than in the first.
    #[error("episode {index} changed between the two passes: {what}")]
    LoaderNotDeterministic {
        /// The episode's index in the dataset.
        index: usize,
        /// What differed.
        what: String,
    },
    /// A loader failed; the message is the loader's.
    #[error("cannot load episode {index}: {message}")]
    Load {
        /// The episode's index in the dataset.
        index: usize,
        /// The loader's description of the failure.
        message: String,
    },
}
