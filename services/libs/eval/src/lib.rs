//! The paper's evaluation protocol, as data: which trials to run, how their outcomes tally, and
//! the report a reader compares with the paper's Table 2 (success full-horizon and per stage,
//! time of successful trials, failure reasons) and Table 3 (one report per sampling plan).
//!
//! - [`plan`]: the trials of an evaluation — seeds, and a different recorded partner episode per
//!   trial, drawn without replacement by the evaluation's seed, so a rerun with the same folder
//!   and seed evaluates against the same partners in the same order.
//! - [`tally`]: trial results folded into per-stage success rates (a stage counts for a trial
//!   when the evaluated role reached it), full-horizon success, the mean and spread of the time
//!   of successful trials, and failures grouped by reason.
//! - [`write`]: the report as JSON, CSV (one row per trial) and an SVG bar chart of success per
//!   stage, self-contained.
//!
//! Running a trial is the caller's (`mate eval` wires the mesh: the policy gateway, the partner's
//! replay, the recorder); this crate holds no Zenoh and no physics, so its arithmetic is tested
//! on its own.

pub mod plan;
pub mod tally;
pub mod write;

pub use plan::{EvalPlan, PlanError, Trial};
pub use tally::{FailureCount, Report, StageRate, TrialResult};
