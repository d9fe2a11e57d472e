//! A renderer worker of the pool.
//!
//! Workers announce themselves with liveliness tokens (`alive/renderer/{id}`) and share the live
//! streams out without a coordinator by rendezvous hashing: robot r's stream belongs to the live
//! worker with the highest `hash(worker id, r)`. When a worker joins or leaves, the others see
//! it in their next membership poll and only the streams of that worker move. Each worker renders
//! its robots from the newest world state (a ring of one: it never works through a backlog)
//! and publishes `CameraFrame`s on `robot/{r}/camera/overview`, stamped with the tick they show.

mod raster;

pub use raster::{M_PER_PX, SIZE_PX, overview};

use mate_keyspace::{Keys, Role};
use mate_mesh::{MeshConfig, MeshError, Publisher, Shutdown, alive_ids, query, subscribe_latest};
use mate_proto::v1;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::time::Duration;

/// Renderer settings.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RendererConfig {
    /// Session id.
    pub session: String,
    /// Worker id (unique in the pool).
    pub id: String,
    /// Render one frame every this many ticks (5 = 10 fps at 50 Hz).
    pub every_ticks: u64,
    /// How often the pool membership is re-read (s).
    pub membership_poll_secs: f64,
    /// How to join the mesh.
    pub mesh: MeshConfig,
}

impl Default for RendererConfig {
    fn default() -> Self {
        Self {
            session: "default".into(),
            id: "renderer-0".into(),
            every_ticks: 5,
            membership_poll_secs: 0.25,
            mesh: MeshConfig::default(),
        }
    }
}

/// Why the renderer stopped.
#[derive(Debug, thiserror::Error)]
pub enum RendererError {
    /// A Zenoh operation failed.
    #[error("mesh failure")]
    Mesh(#[from] MeshError),
}

/// FNV-1a of the worker id and the robot index: stable across processes and versions.
fn rendezvous_score(worker: &str, robot: u32) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in worker.bytes().chain(robot.to_le_bytes()) {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h
}

/// The worker that owns robot `robot`'s stream among `workers`.
pub fn owner(workers: &[String], robot: u32) -> Option<&str> {
    workers
        .iter()
        .max_by_key(|w| (rendezvous_score(w, robot), w.as_str()))
        .map(String::as_str)
}

/// Runs a renderer worker until `shutdown`.
pub async fn run(
    config: RendererConfig,
    session: mate_mesh::Session,
    shutdown: Shutdown,
) -> Result<(), RendererError> {
    let keys = Keys::new(&config.session).map_err(MeshError::from)?;
    let mut latest = subscribe_latest(&session, keys.world_state()).await?;
    let _alive = mate_mesh::declare_alive(&session, &keys, Role::Renderer, &config.id).await?;
    let mut publishers: BTreeMap<u32, Publisher<v1::CameraFrame>> = BTreeMap::new();
    let mut statics: Option<Vec<v1::StaticBox>> = None;
    let mut workers = vec![config.id.clone()];
    let mut poll = tokio::time::interval(Duration::from_secs_f64(config.membership_poll_secs));
    let mut last_tick = None;
    tracing::info!(id = %config.id, "renderer ready");
    loop {
        tokio::select! {
            _ = shutdown.wait() => return Ok(()),
            _ = poll.tick() => {
                if let Ok(ids) = alive_ids(&session, &keys, Role::Renderer).await
                    && !ids.is_empty() {
                        workers = ids;
                    }
            }
            changed = latest.rx.changed() => {
                if changed.is_err() {
                    return Ok(());
                }
                let Some(sample) = latest.rx.borrow_and_update().clone() else { continue };
                let Ok(world) = sample.decode::<v1::WorldState>() else { continue };
                if world.tick % config.every_ticks.max(1) != 0 || last_tick == Some(world.tick) {
                    continue;
                }
                last_tick = Some(world.tick);
                if statics.is_none() {
                    let scene = query::<_, v1::SceneDescription>(&session, &keys.control_scene(), &v1::SceneDescription::default(), Duration::from_secs(1)).await;
                    statics = scene.ok().map(|s| s.static_boxes);
                }
                let robots: Vec<u32> = world.bodies.iter().filter_map(|b| b.robot_index).collect::<std::collections::BTreeSet<_>>().into_iter().collect();
                for robot in robots {
                    if owner(&workers, robot) != Some(config.id.as_str()) {
                        continue;
                    }
                    let Some(image) = overview(&world, statics.as_deref().unwrap_or(&[]), robot) else { continue };
                    if let std::collections::btree_map::Entry::Vacant(slot) = publishers.entry(robot) {
                        slot.insert(Publisher::declare(&session, keys.camera(robot, "overview").map_err(MeshError::from)?).await?);
                    }
                    let frame = v1::CameraFrame {
                        tick: world.tick,
                        robot_index: robot,
                        camera: "overview".into(),
                        format: "mono8".into(),
                        width: SIZE_PX,
                        height: SIZE_PX,
                        data: image,
                        renderer_id: config.id.clone(),
                    };
                    if let Some(publisher) = publishers.get(&robot) {
                        publisher.put(&frame).await?;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rendezvous_moves_only_the_dead_workers_streams() {
        let three: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
        let before: Vec<_> = (0..64)
            .map(|r| owner(&three, r).map(str::to_owned))
            .collect();
        let two: Vec<String> = ["a", "c"].map(String::from).to_vec();
        for r in 0..64u32 {
            let now = owner(&two, r).map(str::to_owned);
            if before[r as usize].as_deref() != Some("b") {
                assert_eq!(
                    now, before[r as usize],
                    "robot {r} moved though its worker lived"
                );
            }
        }
        // Every worker gets some of 64 streams.
        for w in &three {
            assert!(before.iter().any(|o| o.as_deref() == Some(w.as_str())));
        }
        assert!(owner(&[], 0).is_none());
    }
}
