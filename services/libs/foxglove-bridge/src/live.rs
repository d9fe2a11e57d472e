//! The live bridge: a running session's samples served to Foxglove over its WebSocket protocol
//! (`foxglove.sdk.v1`, formerly `foxglove.websocket.v1`: the `foxglove` crate's server), on the
//! same channels with the same schemas as a recording of it: every `mate.v1` key on its
//! recording topic (the key without `mate/v1/{session}`, schema from `mate-keyspace`, the mesh's
//! FileDescriptorSet) and the derived Foxglove channels of [`crate::view`].
//!
//! One task reads a bounded FIFO the Zenoh callback fills (a full FIFO drops and counts); a
//! sample whose encoding does not name its key's schema is not served, and a sample with a view
//! is decoded before anything of it is served. Channels are advertised as their first sample
//! arrives. The static scene is served again every second so that a client that connects
//! during an episode sees it; the scene (robot geometry, static boxes) is asked of the
//! authority at start and again at every episode start.

use crate::view::{Derived, Source, View};
use foxglove::{ChannelBuilder, Context, RawChannel, Schema, WebSocketServer};
use mate_keyspace::{Key, Keys};
use mate_mesh::{MeshError, Received, Shutdown, query, subscribe};
use mate_proto::v1;
use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Samples queued between the Zenoh callback and the bridge task (a few seconds of a two-robot
/// session with cameras).
const QUEUE: usize = 8192;

/// How often the static scene is served again.
const SCENE_EVERY: Duration = Duration::from_secs(1);

/// What `mate foxglove` runs.
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeConfig {
    /// Session id whose keys are served.
    pub session: String,
    /// Address the WebSocket server binds (`127.0.0.1` keeps it local).
    pub host: String,
    /// Port (0: any free port, reported by [`Bridge::port`]).
    pub port: u16,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            session: "default".into(),
            host: "127.0.0.1".into(),
            port: 8765,
        }
    }
}

/// Why the bridge did not start.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// A Zenoh operation failed.
    #[error("mesh failure")]
    Mesh(#[from] MeshError),
    /// The session id is not a valid key chunk.
    #[error("invalid session id")]
    Session(#[source] mate_keyspace::KeyError),
    /// The WebSocket server did not start (address in use, ...).
    #[error("cannot start the Foxglove WebSocket server on {host}:{port}")]
    Server {
        /// Host asked for.
        host: String,
        /// Port asked for.
        port: u16,
        /// The server's error.
        #[source]
        source: foxglove::FoxgloveError,
    },
}

/// A running bridge.
pub struct Bridge {
    port: u16,
    task: tokio::task::JoinHandle<Counts>,
    server: foxglove::WebSocketServerHandle,
}

/// What a bridge served, for its log line at the end.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Samples served on their `mate.v1` channel.
    pub samples: u64,
    /// Derived Foxglove messages served.
    pub derived: u64,
    /// Samples not served: encoding not the key's schema, or undecodable.
    pub refused: u64,
    /// Samples dropped because the FIFO was full.
    pub dropped: u64,
}

impl Bridge {
    /// The port the WebSocket server listens on.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// Waits for the bridge task to end (on the shutdown given to [`start`]), then stops the
    /// server.
    pub async fn finished(self) -> Counts {
        let counts = self.task.await.unwrap_or_default();
        self.server.stop().wait().await;
        counts
    }
}

/// Subscribes to the session, starts the WebSocket server and the bridge task; the task ends on
/// `shutdown`.
pub async fn start(
    config: &BridgeConfig,
    session: mate_mesh::Session,
    shutdown: Shutdown,
) -> Result<Bridge, BridgeError> {
    let keys = Keys::new(&config.session).map_err(BridgeError::Session)?;
    let subscription = subscribe(&session, keys.everything(), QUEUE).await?;
    let context = Context::new();
    let server = WebSocketServer::new()
        .name(format!("mate {}", config.session))
        .context(&context)
        .bind(config.host.clone(), config.port)
        .start()
        .await
        .map_err(|source| BridgeError::Server {
            host: config.host.clone(),
            port: config.port,
            source,
        })?;
    let port = server.port();
    tracing::info!(host = %config.host, port, session = %config.session, "foxglove bridge serving");
    let (rx, stats, guard) = subscription.into_parts();
    let mut served = Served {
        context,
        channels: HashMap::new(),
        prefix: format!("mate/v1/{}", config.session),
        session_id: config.session.clone(),
        counts: Counts::default(),
    };
    let task = tokio::spawn(async move {
        let _guard = guard;
        let view = View::new(fetch_scene(&session, &keys).await.as_ref());
        let mut rx = rx;
        let mut bridge = Task {
            session,
            keys,
            view,
            last_scene: Instant::now(),
            period_nanos: mate_proto::DEFAULT_PERIOD_NANOS,
        };
        loop {
            let received = tokio::select! {
                _ = shutdown.wait() => break,
                r = rx.recv() => match r {
                    Some(r) => r,
                    None => break,
                },
            };
            bridge.sample(&mut served, received).await;
        }
        served.counts.dropped = stats.dropped();
        served.counts
    });
    Ok(Bridge { port, task, server })
}

async fn fetch_scene(session: &mate_mesh::Session, keys: &Keys) -> Option<v1::SceneDescription> {
    match query::<_, v1::SceneDescription>(
        session,
        &keys.control_scene(),
        &v1::SceneDescription::default(),
        Duration::from_secs(2),
    )
    .await
    {
        Ok(scene) => Some(scene),
        Err(err) => {
            tracing::warn!(error = %mate_mesh::error_chain(&err), "scene not available; robots drawn as the built-in G1");
            None
        }
    }
}

/// The Foxglove side: one raw channel per topic, created on its first message.
struct Served {
    context: Arc<Context>,
    channels: HashMap<String, Arc<RawChannel>>,
    prefix: String,
    session_id: String,
    counts: Counts,
}

impl Served {
    fn log(&mut self, topic: &str, schema: &str, schema_data: &'static [u8], payload: &[u8]) {
        self.log_cow(
            topic,
            schema,
            std::borrow::Cow::Borrowed(schema_data),
            payload,
        );
    }

    fn log_cow(
        &mut self,
        topic: &str,
        schema: &str,
        schema_data: std::borrow::Cow<'static, [u8]>,
        payload: &[u8],
    ) {
        let channel = match self.channels.get(topic) {
            Some(c) => c,
            None => {
                let built = ChannelBuilder::new(topic)
                    .context(&self.context)
                    .message_encoding("protobuf")
                    .schema(Schema::new(schema, "protobuf", schema_data))
                    .add_metadata("session", &self.session_id)
                    .build_raw();
                match built {
                    Ok(c) => self.channels.entry(topic.to_owned()).or_insert(c),
                    Err(err) => {
                        tracing::warn!(topic, error = %err, "cannot advertise channel");
                        return;
                    }
                }
            }
        };
        channel.log(payload);
    }

    fn log_derived(&mut self, derived: Vec<Derived>) {
        for d in derived {
            self.log_cow(&d.topic, &d.schema, d.schema_data, &d.payload);
            self.counts.derived += 1;
        }
    }
}

/// The mesh side: decoding, the view, the scene.
struct Task {
    session: mate_mesh::Session,
    keys: Keys,
    view: View,
    last_scene: Instant,
    /// The tick period the authority last announced (its `Tick.period_nanos`).
    period_nanos: u64,
}

/// Decodes a sample whose view needs the message.
fn decode<M: mate_codec::Wire>(received: &Received) -> Option<M> {
    mate_codec::decode::<M>(&received.payload, &received.encoding).ok()
}

impl Task {
    async fn sample(&mut self, served: &mut Served, received: Received) {
        let Ok(parsed) = mate_keyspace::parse(&received.key) else {
            return;
        };
        if parsed.session != self.keys.session() {
            return;
        }
        let Some(schema) = parsed.key.schema() else {
            return;
        };
        if mate_codec::schema_of(&received.encoding).as_deref() != Some(schema) {
            served.counts.refused += 1;
            return;
        }
        // Recording time is sim time (tick × period); live, Foxglove orders by receive time and
        // the derived messages carry the sim time of their tick.
        let derived = match &parsed.key {
            Key::Tick => {
                let Some(tick) = decode::<v1::Tick>(&received) else {
                    served.counts.refused += 1;
                    return;
                };
                if tick.period_nanos > 0 {
                    self.period_nanos = tick.period_nanos;
                }
                Vec::new()
            }
            Key::WorldState => {
                let Some(world) = decode::<v1::WorldState>(&received) else {
                    served.counts.refused += 1;
                    return;
                };
                if self.last_scene.elapsed() >= SCENE_EVERY {
                    self.view.repeat_scene();
                    self.last_scene = Instant::now();
                }
                self.view
                    .derive(Source::WorldState(&world), world.sim_time_nanos)
            }
            Key::RobotState(robot) => {
                let Some(state) = decode::<v1::RobotState>(&received) else {
                    served.counts.refused += 1;
                    return;
                };
                if state.robot_index != *robot {
                    served.counts.refused += 1;
                    return;
                }
                let sim_nanos = state.tick.saturating_mul(self.period_nanos);
                self.view.derive(Source::RobotState(&state), sim_nanos)
            }
            Key::Camera(robot, camera) => {
                let Some(frame) = decode::<v1::CameraFrame>(&received) else {
                    served.counts.refused += 1;
                    return;
                };
                if frame.robot_index != *robot || frame.camera != *camera {
                    served.counts.refused += 1;
                    return;
                }
                let sim_nanos = frame.tick.saturating_mul(self.period_nanos);
                self.view.derive(Source::CameraFrame(&frame), sim_nanos)
            }
            Key::CameraCalibration(robot, camera) => {
                let Some(c) = decode::<v1::CameraCalibration>(&received) else {
                    served.counts.refused += 1;
                    return;
                };
                if c.robot_index != *robot || c.camera != *camera {
                    served.counts.refused += 1;
                    return;
                }
                self.view.derive(Source::CameraCalibration(&c), 0)
            }
            Key::WorldEvents => {
                let Some(event) = decode::<v1::Event>(&received) else {
                    served.counts.refused += 1;
                    return;
                };
                if let Some(v1::event::Kind::EpisodeStarted(_)) = event.kind {
                    // A new episode may be another task: its scene and robots.
                    self.view = View::new(fetch_scene(&self.session, &self.keys).await.as_ref());
                    self.last_scene = Instant::now();
                }
                Vec::new()
            }
            _ => Vec::new(),
        };
        let topic = received
            .key
            .strip_prefix(served.prefix.as_str())
            .unwrap_or(&received.key)
            .to_owned();
        served.log(
            &topic,
            schema,
            mate_proto::FILE_DESCRIPTOR_SET,
            &received.payload,
        );
        served.counts.samples += 1;
        served.log_derived(derived);
    }
}
