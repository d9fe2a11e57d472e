//! Operator sources: where a gateway's whole-body commands come from.
//!
//! A source is asked once per tick for the command aimed at the next tick, given the robot's
//! latest state. The gateway itself serves the operator console ([`crate::console`]), the replay
//! of a recorded robot's commands ([`crate::replay`]) and the kinematic replay of its recorded
//! states ([`crate::kinematic`]); any other (the scripted roles of
//! `mate-pilot`, a policy) is built by the gateway's caller through a [`SourceFactory`] once the
//! claim has said which role the robot plays, so the gateway never links the pilot or the world.

use mate_proto::domain::{BodyCommand, KinematicState};
use mate_proto::v1;
use std::future::Future;
use std::path::PathBuf;
use std::pin::Pin;

/// What [`OperatorSource::prepare`] may ask the gateway to await.
pub type Preparing<'a> = Pin<Box<dyn Future<Output = ()> + Send + 'a>>;

/// Produces one whole-body command per tick.
pub trait OperatorSource: Send {
    /// The command for `target_tick`, knowing the robot's latest state (if any yet).
    fn command(&mut self, target_tick: u64, state: Option<&v1::RobotState>) -> BodyCommand;

    /// The state to impose at `target_tick`, sent with the command [`OperatorSource::command`]
    /// just gave for it (kinematic replay, [`crate::kinematic`]); `None`, the default, for every
    /// source that drives its robot.
    fn imposed_state(&mut self, _target_tick: u64) -> Option<KinematicState> {
        None
    }

    /// Whether the source reads world states (the gateway then subscribes to them).
    fn wants_world(&self) -> bool {
        false
    }

    /// The world state of the latest tick, given before [`OperatorSource::command`] is asked
    /// for the command answering that tick.
    fn observe_world(&mut self, _world: &v1::WorldState) {}

    /// Called before [`OperatorSource::command`] for `target_tick` with the same state and the
    /// tick being answered: a source that must wait for something first (a policy awaiting its
    /// action) returns the wait, bounded by its own timeout, and the gateway awaits it (or its
    /// shutdown). Sources that answer at once return `None`, the default.
    fn prepare<'a>(
        &'a mut self,
        _target_tick: u64,
        _state: Option<&'a v1::RobotState>,
        _tick: &'a v1::Tick,
    ) -> Option<Preparing<'a>> {
        None
    }
}

/// What a [`SourceFactory`] is told once the robot is claimed.
#[derive(Debug, Clone, Copy)]
pub struct Claimed<'a> {
    /// The scene the authority runs (its file's text and the robot files).
    pub scene: &'a v1::SceneDescription,
    /// The role the claimed robot plays in it.
    pub role: &'a str,
    /// The claimed robot's index.
    pub robot: u32,
    /// The gateway's seed (`GatewayConfig::seed`).
    pub seed: u64,
    /// The authority's control period (s).
    pub period_secs: f64,
}

/// Builds the operator source once the claim is known; an `Err` names why the scene cannot be
/// driven by it (the gateway then stops with [`crate::GatewayError::Scene`]).
pub type SourceFactory =
    Box<dyn FnOnce(&Claimed<'_>) -> Result<Box<dyn OperatorSource>, String> + Send>;

/// Which source drives the gateway's robot; chosen by the caller (the composition root).
pub enum Operator {
    /// The operator console, served over HTTP (or HTTPS with `tls`) on `bind`.
    Console {
        /// Address to serve on ([`crate::console::DEFAULT_BIND`] unless the operator chose).
        bind: String,
        /// Certificate chain and key for HTTPS (WebXR needs a secure context).
        tls: Option<crate::console::TlsFiles>,
        /// The token a client presents to open the console's socket.
        token: crate::console::access::OperatorToken,
        /// Told the address and URL once the console listens (the caller prints the URL).
        started: Option<tokio::sync::oneshot::Sender<crate::console::ConsoleStarted>>,
    },
    /// The commands robot `GatewayConfig::robot` received in this episode file.
    Replay(PathBuf),
    /// Kinematic state replay of robot `GatewayConfig::robot` from this episode file: per tick
    /// its recorded applied command, with its recorded state to impose ([`crate::kinematic`]).
    Kinematic(PathBuf),
    /// A policy over the policy protocol ([`crate::policy`]); what it did is counted in the
    /// counters given.
    Policy(
        crate::policy::PolicyConfig,
        std::sync::Arc<crate::policy::PolicyCounters>,
    ),
    /// A source the caller builds once the claim is known.
    Build(SourceFactory),
}

impl Operator {
    /// The source's kind, for device ids and logs: `console`, `replay`, `kinematic`, `policy`
    /// or `scripted`.
    pub fn kind(&self) -> &'static str {
        match self {
            Operator::Console { .. } => "console",
            Operator::Replay(_) => "replay",
            Operator::Kinematic(_) => "kinematic",
            Operator::Policy(..) => "policy",
            Operator::Build(_) => "scripted",
        }
    }
}

impl std::fmt::Debug for Operator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Operator::Console {
                bind, tls, token, ..
            } => f
                .debug_struct("Console")
                .field("bind", bind)
                .field("tls", tls)
                .field("token", token)
                .finish_non_exhaustive(),
            Operator::Replay(path) => f.debug_tuple("Replay").field(path).finish(),
            Operator::Kinematic(path) => f.debug_tuple("Kinematic").field(path).finish(),
            Operator::Policy(config, _) => f.debug_tuple("Policy").field(config).finish(),
            Operator::Build(_) => f.write_str("Build(..)"),
        }
    }
}
