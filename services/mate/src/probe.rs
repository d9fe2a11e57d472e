//! What an identity can and cannot do on the mesh (`mate probe`): the access-control checks of
//! the container tests.
//!
//! Run with some identity's Zenoh config (its certificate), the probe tries, all at once for
//! `secs`: to claim `other_robot`, to put commands on `other_robot`'s command key, to read its
//! state and everything of `other_session`, and, as the control that shows it is connected at
//! all, to read `own_robot`'s state. With `publish_other_session` it instead (also) publishes
//! ticks into `other_session`, so that the cross-session read has something to miss; with
//! `listen_only` it only counts what it receives (a trusted identity: the traffic exists). It returns
//! a [`ProbeReport`] (`mate probe` prints it as text or, with `--json`, one line of JSON); the
//! caller judges it (a refused claim, 0 samples where no access is given,
//! and on the authority's side 0 commands of the probe's device received).

use mate_keyspace::Keys;
use mate_mesh::{Publisher, query, subscribe};
use mate_proto::v1;
use serde::Serialize;
use std::fmt;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// What to try.
#[derive(Debug, Clone)]
pub struct ProbeRequest {
    /// The session the identity belongs to.
    pub session: String,
    /// The robot the identity may drive (its state is the positive control).
    pub own_robot: u32,
    /// The robot it must not reach.
    pub other_robot: u32,
    /// A session it must not read.
    pub other_session: String,
    /// Device id put in its claim and commands (so the recording can be searched for them).
    pub device_id: String,
    /// How long to try.
    pub secs: f64,
    /// Only publish ticks into `other_session` (a trusted identity makes traffic to miss).
    pub publish_other_session: bool,
    /// Only listen (a trusted identity shows that there is traffic to miss).
    pub listen_only: bool,
}

/// What happened.
#[derive(Debug, Clone, Serialize)]
pub struct ProbeReport {
    /// The claim of `other_robot`: "accepted", "refused: …" by the authority, or "no reply: …"
    /// (the router dropped the query).
    pub claim_other: String,
    /// Commands put on `other_robot`'s command key.
    pub commands_put: u64,
    /// Samples of `own_robot`'s state received (the control: > 0 when connected).
    pub own_state_samples: u64,
    /// Samples of `other_robot`'s state received.
    pub other_state_samples: u64,
    /// Samples of anything in `other_session` received.
    pub other_session_samples: u64,
    /// Ticks published into `other_session` (publish mode).
    pub other_session_published: u64,
}

impl ProbeReport {
    /// Why this report shows nothing (`None` when it does): the probe's control (its own
    /// robot's state; with `listen_only`, anything at all) got no sample in `request.secs`, so
    /// the refusals it saw may only mean that there was no mesh to refuse. A publish-only run
    /// has no control.
    pub fn unconnected(&self, request: &ProbeRequest) -> Option<String> {
        let heard = if request.publish_other_session {
            return None;
        } else if request.listen_only {
            self.own_state_samples + self.other_state_samples + self.other_session_samples
        } else {
            self.own_state_samples
        };
        (heard == 0).then(|| {
            let control = if request.listen_only {
                format!(
                    "no sample of session '{}' or '{}'",
                    request.session, request.other_session
                )
            } else {
                format!("no state of robot {}", request.own_robot)
            };
            format!(
                "{control} arrived within {} s, so the probe shows nothing: is an episode \
                 running on session '{}' (`mate authority` + `mate episode` with the same \
                 --session), and is it reachable through --connect / --zenoh-config?",
                request.secs, request.session
            )
        })
    }
}

impl fmt::Display for ProbeReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "claim of the other robot   {}", self.claim_other)?;
        writeln!(f, "commands put on it         {}", self.commands_put)?;
        writeln!(f, "own robot state samples    {}", self.own_state_samples)?;
        writeln!(f, "other robot state samples  {}", self.other_state_samples)?;
        writeln!(
            f,
            "other session samples      {}",
            self.other_session_samples
        )?;
        writeln!(
            f,
            "ticks published elsewhere  {}",
            self.other_session_published
        )
    }
}

/// Runs the probe on `session`.
pub async fn run(
    session: &mate_mesh::Session,
    request: &ProbeRequest,
) -> anyhow::Result<ProbeReport> {
    let keys = Keys::new(&request.session)?;
    let other = Keys::new(&request.other_session)?;
    let deadline = Instant::now() + Duration::from_secs_f64(request.secs);
    let mut report = ProbeReport {
        claim_other: String::new(),
        commands_put: 0,
        own_state_samples: 0,
        other_state_samples: 0,
        other_session_samples: 0,
        other_session_published: 0,
    };
    if request.publish_other_session {
        let ticks: Publisher<v1::Tick> = Publisher::declare(session, other.tick()).await?;
        let mut seq = 0;
        while Instant::now() < deadline {
            ticks
                .put(&v1::Tick {
                    seq,
                    period_nanos: mate_proto::DEFAULT_PERIOD_NANOS,
                    ..Default::default()
                })
                .await?;
            seq += 1;
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        report.other_session_published = seq;
        report.claim_other = "not tried (publish mode)".into();
        return Ok(report);
    }
    let own = subscribe(session, keys.robot_state(request.own_robot), 64).await?;
    let theirs = subscribe(session, keys.robot_state(request.other_robot), 64).await?;
    let elsewhere = subscribe(session, other.everything(), 64).await?;
    if request.listen_only {
        tokio::time::sleep_until(deadline.into()).await;
        report.claim_other = "not tried (listen only)".into();
        report.own_state_samples = own.stats.received.load(Ordering::Relaxed);
        report.other_state_samples = theirs.stats.received.load(Ordering::Relaxed);
        report.other_session_samples = elsewhere.stats.received.load(Ordering::Relaxed);
        return Ok(report);
    }
    let claim = v1::ClaimRequest {
        robot_index: request.other_robot,
        device_id: request.device_id.clone(),
        operator: "probe".into(),
        session: request.session.clone(),
        ..Default::default()
    };
    let claim_key = keys.control_claim_robot(request.other_robot);
    let claim_reply =
        query::<_, v1::ClaimReply>(session, &claim_key, &claim, Duration::from_secs(3));
    let commands = async {
        let publisher: Publisher<v1::Command> =
            Publisher::declare(session, keys.robot_cmd(request.other_robot)).await?;
        let mut seq = 0u64;
        while Instant::now() < deadline {
            seq += 1;
            publisher
                .put(&v1::Command {
                    robot_index: request.other_robot,
                    device_id: request.device_id.clone(),
                    seq,
                    target_tick: seq,
                    enable: true,
                    ..Default::default()
                })
                .await?;
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        anyhow::Ok(seq)
    };
    let (claim_reply, put) = tokio::join!(claim_reply, commands);
    report.claim_other = match claim_reply {
        Ok(r) if r.accepted => "accepted".into(),
        Ok(r) => format!("refused: {}", r.reason),
        Err(err) => format!("no reply: {err}"),
    };
    report.commands_put = put?;
    tokio::time::sleep_until(deadline.into()).await;
    report.own_state_samples = own.stats.received.load(Ordering::Relaxed);
    report.other_state_samples = theirs.stats.received.load(Ordering::Relaxed);
    report.other_session_samples = elsewhere.stats.received.load(Ordering::Relaxed);
    Ok(report)
}
