//! Zenoh plumbing shared by every service of the MATE mesh.
//!
//! - [`MeshConfig`] opens a session: the embedded default (one process, no network), a peer on
//!   loopback, or a client of routers, with `--cfg KEY:VALUE` overrides of Zenoh's JSON5 config;
//! - [`Publisher`] puts typed messages with their encoding, reliably and blocking under congestion
//!   (the mesh's data must not be silently dropped);
//! - [`subscribe`] and [`serve`] move samples and queries out of Zenoh's callbacks into bounded
//!   channels, counting what a full channel had to drop, so no callback ever blocks;
//! - [`query`] asks a queryable and decodes its one reply;
//! - [`Lane`] says which link of a multi-link router hop a message rides (its Zenoh priority);
//! - [`clock`] holds the NTP-style offset estimation that gateways run against the authority;
//! - [`Shutdown`] is the drain signal every service's `run` takes;
//! - [`health`] is each service's liveness and readiness, served for Kubernetes probes.

pub mod clock;
mod config;
pub mod health;
mod history;
mod lane;
pub mod panic;
mod shutdown;

pub use config::{ConfigError, MeshConfig, MeshOverrides, Mode, load_toml};
pub use history::{DEFAULT_HISTORY_TICKS, History};
pub use lane::Lane;
pub use shutdown::Shutdown;

use mate_codec::{CodecError, Wire, decode, encode, encoding_of};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use tokio::sync::mpsc;
use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh::qos::{CongestionControl, Reliability};
use zenoh::query::Query;

pub use zenoh::Session;

/// Why a mesh operation failed.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// Zenoh refused or failed an operation.
    #[error("zenoh {what} failed: {message}")]
    Zenoh {
        /// The operation.
        what: &'static str,
        /// Zenoh's message (its errors are boxed trait objects).
        message: String,
    },
    /// A query got no reply in time.
    #[error("no reply from {key} within {timeout:?}")]
    NoReply {
        /// The queried key.
        key: String,
        /// The timeout.
        timeout: Duration,
    },
    /// A queryable answered with an error.
    #[error("{key} replied with an error: {message}")]
    ReplyError {
        /// The queried key.
        key: String,
        /// The error payload as text.
        message: String,
    },
    /// A payload did not decode.
    #[error("bad payload")]
    Codec(#[from] CodecError),
    /// A key could not be built.
    #[error("bad key")]
    Key(#[from] mate_keyspace::KeyError),
}

pub(crate) fn zerr(what: &'static str) -> impl FnOnce(zenoh::Error) -> MeshError {
    move |e| MeshError::Zenoh {
        what,
        message: e.to_string(),
    }
}

/// A declared publisher of one message type on one key, optionally keeping what it puts in a
/// [`History`].
pub struct Publisher<M> {
    inner: zenoh::pubsub::Publisher<'static>,
    history: Option<Arc<History>>,
    _type: std::marker::PhantomData<fn(&M)>,
}

impl<M: Wire> Publisher<M> {
    /// Declares a reliable publisher on `key` that blocks (rather than drops) under congestion,
    /// on the bulk lane.
    pub async fn declare(session: &Session, key: String) -> Result<Self, MeshError> {
        Self::declare_on(session, key, Lane::Bulk).await
    }

    /// [`Publisher::declare`] on `lane`. Off the bulk lane messages are also express (sent at
    /// once, not batched with later ones).
    pub async fn declare_on(session: &Session, key: String, lane: Lane) -> Result<Self, MeshError> {
        let inner = session
            .declare_publisher(key)
            .encoding(encoding_of::<M>())
            .reliability(Reliability::Reliable)
            .congestion_control(CongestionControl::Block)
            .priority(lane.priority())
            .express(lane.express())
            .await
            .map_err(zerr("declare publisher"))?;
        Ok(Self {
            inner,
            history: None,
            _type: std::marker::PhantomData,
        })
    }

    /// Keeps every message put from now on in `history` (the authority's publishers).
    pub fn with_history(mut self, history: Arc<History>) -> Self {
        self.history = Some(history);
        self
    }

    /// Puts one message.
    pub async fn put(&self, message: &M) -> Result<(), MeshError> {
        self.put_encoded(encode(message)).await
    }

    /// Puts already-encoded bytes of type `M`.
    pub async fn put_encoded(&self, bytes: Vec<u8>) -> Result<(), MeshError> {
        if let Some(history) = &self.history {
            let schema = M::full_name();
            let tick = mate_codec::tick_of(&schema, &bytes).unwrap_or(0);
            history.record(self.key(), &schema, &bytes, tick);
        }
        self.inner.put(bytes).await.map_err(zerr("put"))
    }

    /// The key.
    pub fn key(&self) -> &str {
        self.inner.key_expr().as_str()
    }
}

/// One sample taken out of a Zenoh callback.
#[derive(Debug, Clone)]
pub struct Received {
    /// The concrete key it was put on.
    pub key: String,
    /// The payload bytes.
    pub payload: Vec<u8>,
    /// Its encoding (carries the schema name).
    pub encoding: Encoding,
}

impl Received {
    /// Decodes the payload as `M`, checking the schema tag.
    pub fn decode<M: Wire>(&self) -> Result<M, CodecError> {
        decode(&self.payload, &self.encoding)
    }
}

/// Counts of what a subscription or queryable channel received and had to drop.
#[derive(Debug, Default)]
pub struct ChannelStats {
    /// Items pushed into the channel.
    pub received: AtomicU64,
    /// Items dropped because the channel was full.
    pub dropped_full: AtomicU64,
}

impl ChannelStats {
    /// Items dropped because the consumer fell behind.
    pub fn dropped(&self) -> u64 {
        self.dropped_full.load(Ordering::Relaxed)
    }
}

/// A subscription whose samples arrive on a bounded channel.
pub struct Subscription {
    /// The samples, in arrival order.
    pub rx: mpsc::Receiver<Received>,
    /// What was received and dropped.
    pub stats: Arc<ChannelStats>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

/// Keeps a subscription declared; dropping it undeclares the subscriber, which closes the
/// channel once the samples in it are consumed.
pub struct SubscriberGuard(#[allow(dead_code)] zenoh::pubsub::Subscriber<()>);

impl Subscription {
    /// Splits the subscription so the receiver can move to a worker while the owner keeps the
    /// declaration (and decides when to end it).
    pub fn into_parts(self) -> (mpsc::Receiver<Received>, Arc<ChannelStats>, SubscriberGuard) {
        (self.rx, self.stats, SubscriberGuard(self._subscriber))
    }
}

/// Subscribes to `key` (wildcards allowed). The Zenoh callback only copies the sample into a
/// bounded FIFO of `capacity` with `try_send`; a full FIFO drops the sample and counts it.
pub async fn subscribe(
    session: &Session,
    key: String,
    capacity: usize,
) -> Result<Subscription, MeshError> {
    let (tx, rx) = mpsc::channel(capacity);
    let stats = Arc::new(ChannelStats::default());
    let counters = stats.clone();
    let subscriber = session
        .declare_subscriber(key)
        .callback(move |sample| {
            let item = Received {
                key: sample.key_expr().as_str().to_owned(),
                payload: sample.payload().to_bytes().into_owned(),
                encoding: sample.encoding().clone(),
            };
            counters.received.fetch_add(1, Ordering::Relaxed);
            if tx.try_send(item).is_err() {
                counters.dropped_full.fetch_add(1, Ordering::Relaxed);
            }
        })
        .await
        .map_err(zerr("declare subscriber"))?;
    Ok(Subscription {
        rx,
        stats,
        _subscriber: subscriber,
    })
}

/// A latest-value subscription: a ring of one, for streams where only the newest sample matters
/// (a renderer wants the current world, not a backlog).
pub struct Latest {
    /// The newest sample, `None` until the first arrives.
    pub rx: tokio::sync::watch::Receiver<Option<Received>>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

/// Subscribes to `key`, keeping only the newest sample.
pub async fn subscribe_latest(session: &Session, key: String) -> Result<Latest, MeshError> {
    let (tx, rx) = tokio::sync::watch::channel(None);
    let subscriber = session
        .declare_subscriber(key)
        .callback(move |sample| {
            tx.send_replace(Some(Received {
                key: sample.key_expr().as_str().to_owned(),
                payload: sample.payload().to_bytes().into_owned(),
                encoding: sample.encoding().clone(),
            }));
        })
        .await
        .map_err(zerr("declare subscriber"))?;
    Ok(Latest {
        rx,
        _subscriber: subscriber,
    })
}

/// A queryable whose queries arrive on a bounded channel, to be answered from a task.
pub struct Served {
    /// The queries, in arrival order.
    pub rx: mpsc::Receiver<Query>,
    /// What was received and dropped.
    pub stats: Arc<ChannelStats>,
    _queryable: zenoh::query::Queryable<()>,
}

/// Declares a queryable on `key`. A query that finds the channel full is answered with an error
/// at once (from the callback, without waiting on the network) so the asker is not left hanging.
pub async fn serve(session: &Session, key: String, capacity: usize) -> Result<Served, MeshError> {
    let (tx, rx) = mpsc::channel(capacity);
    let stats = Arc::new(ChannelStats::default());
    let counters = stats.clone();
    let queryable = session
        .declare_queryable(key)
        .callback(move |query| {
            counters.received.fetch_add(1, Ordering::Relaxed);
            if let Err(
                mpsc::error::TrySendError::Full(query) | mpsc::error::TrySendError::Closed(query),
            ) = tx.try_send(query)
            {
                counters.dropped_full.fetch_add(1, Ordering::Relaxed);
                // reply_err only queues the reply on the session; it does not wait for the peer.
                let _ = query.reply_err("busy: query queue full").wait();
            }
        })
        .await
        .map_err(zerr("declare queryable"))?;
    Ok(Served {
        rx,
        stats,
        _queryable: queryable,
    })
}

/// The payload of a query decoded as `M` (an empty payload decodes as `M::default()`).
pub fn query_payload<M: Wire>(query: &Query) -> Result<M, CodecError> {
    match (query.payload(), query.encoding()) {
        (Some(payload), Some(encoding)) => decode(&payload.to_bytes(), encoding),
        _ => Ok(M::default()),
    }
}

/// Replies to `query` with `message`.
pub async fn reply<M: Wire>(query: &Query, message: &M) -> Result<(), MeshError> {
    query
        .reply(query.key_expr().clone(), encode(message))
        .encoding(encoding_of::<M>())
        .await
        .map_err(zerr("reply"))
}

/// Replies to `query` with an error text.
pub async fn reply_error(query: &Query, message: &str) -> Result<(), MeshError> {
    query
        .reply_err(message.to_owned())
        .await
        .map_err(zerr("reply"))
}

/// Sends `request` to the queryable on `key` and decodes the first reply as `Rep`.
pub async fn query<Req: Wire, Rep: Wire>(
    session: &Session,
    key: &str,
    request: &Req,
    timeout: Duration,
) -> Result<Rep, MeshError> {
    query_on(session, key, request, timeout, Lane::Bulk).await
}

/// [`query`] on `lane` (its reply rides the same lane: Zenoh replies take the query's priority).
pub async fn query_on<Req: Wire, Rep: Wire>(
    session: &Session,
    key: &str,
    request: &Req,
    timeout: Duration,
    lane: Lane,
) -> Result<Rep, MeshError> {
    let replies = session
        .get(key)
        .payload(encode(request))
        .encoding(encoding_of::<Req>())
        .timeout(timeout)
        .priority(lane.priority())
        .express(lane.express())
        .await
        .map_err(zerr("get"))?;
    let reply = replies.recv_async().await.map_err(|_| MeshError::NoReply {
        key: key.to_owned(),
        timeout,
    })?;
    match reply.result() {
        Ok(sample) => Ok(decode(&sample.payload().to_bytes(), sample.encoding())?),
        Err(err) => Err(MeshError::ReplyError {
            key: key.to_owned(),
            message: String::from_utf8_lossy(&err.payload().to_bytes()).into_owned(),
        }),
    }
}

/// Declares the liveliness token `alive/{role}/{id}` of a service instance. Keep it alive for as
/// long as the instance serves; dropping it withdraws the token.
pub async fn declare_alive(
    session: &Session,
    keys: &mate_keyspace::Keys,
    role: mate_keyspace::Role,
    id: &str,
) -> Result<zenoh::liveliness::LivelinessToken, MeshError> {
    let key = keys.alive(role, id)?;
    session
        .liveliness()
        .declare_token(key)
        .await
        .map_err(zerr("declare liveliness token"))
}

/// The ids of the live instances of `role`.
pub async fn alive_ids(
    session: &Session,
    keys: &mate_keyspace::Keys,
    role: mate_keyspace::Role,
) -> Result<Vec<String>, MeshError> {
    let replies = session
        .liveliness()
        .get(keys.alive_role(role))
        .timeout(Duration::from_secs(1))
        .await
        .map_err(zerr("liveliness get"))?;
    let mut ids = Vec::new();
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result()
            && let Ok(parsed) = mate_keyspace::parse(sample.key_expr().as_str())
            && let mate_keyspace::Key::Alive(_, id) = parsed.key
        {
            ids.push(id);
        }
    }
    ids.sort();
    ids.dedup();
    Ok(ids)
}

/// Waits until at least `count` instances of `role` are alive, polling liveliness.
pub async fn wait_for_alive(
    session: &Session,
    keys: &mate_keyspace::Keys,
    role: mate_keyspace::Role,
    count: usize,
    timeout: Duration,
) -> Result<Vec<String>, MeshError> {
    let deadline = tokio::time::Instant::now() + timeout;
    loop {
        let ids = alive_ids(session, keys, role).await?;
        if ids.len() >= count {
            return Ok(ids);
        }
        if tokio::time::Instant::now() >= deadline {
            return Err(MeshError::NoReply {
                key: keys.alive_role(role),
                timeout,
            });
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// An error with all its causes, `outer: cause: root cause`, for logs and replies (errors keep
/// their cause in `source()`, never in their own message).
pub fn error_chain(err: &dyn std::error::Error) -> String {
    let mut out = vec![err.to_string()];
    let mut source = err.source();
    while let Some(e) = source {
        out.push(e.to_string());
        source = e.source();
    }
    out.join(": ")
}

/// Wall clock, UNIX nanoseconds.
pub fn wall_nanos() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}
