//! A re-render's input read and cut into leases: the recorded episode's start event and world
//! states, the camera ticks' frames in (tick, camera, robot) order, chunked, and the setup every
//! worker renders them with.

use super::{CamerasFile, FrameJob, RenderOptions, RerenderError, camera_ticks};
use crate::offline::{OfflineCamera, OfflineSetup};
use mate_proto::v1;
use mate_render::Appearance;
use std::collections::BTreeMap;
use std::path::Path;

/// A recorded episode's world states and start event.
struct Episode {
    started: v1::EpisodeStarted,
    worlds: BTreeMap<u64, v1::WorldState>,
}

fn read_episode(bytes: &[u8], path: &Path) -> Result<Episode, RerenderError> {
    let stream = mcap::MessageStream::new_with_options(
        bytes,
        enumset::enum_set!(mcap::read::Options::IgnoreEndMagic),
    )
    .map_err(|source| RerenderError::NotMcap {
        path: path.to_owned(),
        source,
    })?;
    let mut started = None;
    let mut worlds = BTreeMap::new();
    for message in stream {
        // A file cut short by a crash ends at its last whole message.
        let Ok(message) = message else { break };
        match message.channel.schema.as_ref().map(|s| s.name.as_str()) {
            Some("mate.v1.WorldState") => {
                let world: v1::WorldState =
                    mate_codec::decode_untagged(&message.data).map_err(|source| {
                        RerenderError::Decode {
                            path: path.to_owned(),
                            source,
                        }
                    })?;
                worlds.insert(world.tick, world);
            }
            Some("mate.v1.Event") => {
                if let Ok(v1::Event {
                    kind: Some(v1::event::Kind::EpisodeStarted(s)),
                    ..
                }) = mate_codec::decode_untagged::<v1::Event>(&message.data)
                {
                    started.get_or_insert(s);
                }
            }
            _ => {}
        }
    }
    let started = started.ok_or_else(|| RerenderError::NoStart {
        path: path.to_owned(),
    })?;
    if worlds.is_empty() {
        return Err(RerenderError::NoWorlds {
            path: path.to_owned(),
        });
    }
    Ok(Episode { started, worlds })
}

/// A re-render, prepared: the input, the frames cut into chunks, and what renders them.
pub(super) struct Prepared {
    /// The input file's bytes (copied into the output).
    pub bytes: Vec<u8>,
    /// The recorded episode.
    pub episode_id: String,
    /// Its tick period (ns).
    pub period_nanos: u64,
    /// What every worker renders with.
    pub setup: OfflineSetup,
    /// The episode's scene.
    pub scene: mate_scene::Scene,
    /// The robot.
    pub robot: mate_kinematics::RobotModel,
    /// The frames, chunk by chunk: one lease each.
    pub chunks: Vec<Vec<FrameJob>>,
    /// The recorded world states by tick.
    pub worlds: BTreeMap<u64, v1::WorldState>,
}

pub(super) fn prepare(
    input: &Path,
    cameras: &CamerasFile,
    appearance: &Appearance,
    options: &RenderOptions,
) -> Result<Prepared, RerenderError> {
    let bytes = std::fs::read(input).map_err(|source| RerenderError::Read {
        path: input.to_owned(),
        source,
    })?;
    let episode = read_episode(&bytes, input)?;
    let scene =
        mate_scene::load_scene(&episode.started.task).map_err(|source| RerenderError::Scene {
            task: episode.started.task.clone(),
            source,
        })?;
    let robot = mate_kinematics::RobotModel::builtin_g1().map_err(RerenderError::Robot)?;
    let ticks: Vec<u64> = episode.worlds.keys().copied().collect();
    // A recording that does not say its period was made at the default one.
    let period_nanos = match episode.started.period_nanos {
        0 => mate_proto::DEFAULT_PERIOD_NANOS,
        p => p,
    };
    let frame_ticks = camera_ticks(&ticks, period_nanos, cameras.fps);
    let mut jobs = Vec::new();
    for &tick in &frame_ticks {
        let present = mate_render::SceneModel::robots_in(&episode.worlds[&tick]);
        for (c, spec) in cameras.cameras.iter().enumerate() {
            for &r in &present {
                if spec.robots.as_ref().is_none_or(|rs| rs.contains(&r)) {
                    jobs.push(FrameJob {
                        tick,
                        camera: c,
                        robot: r,
                    });
                }
            }
        }
    }
    let chunk_frames = options.chunk_frames.max(1);
    let chunks: Vec<Vec<FrameJob>> = jobs
        .chunks(chunk_frames)
        .map(<[FrameJob]>::to_vec)
        .collect();
    let setup = OfflineSetup {
        scene: episode.started.task.clone(),
        scene_sha256: mate_scene::scene_sha256(&scene),
        cameras: cameras
            .cameras
            .iter()
            .map(|c| OfflineCamera {
                name: c.name.clone(),
                mount: c.mount.clone(),
                xyz_m: c.xyz_m,
                rpy_rad: c.rpy_rad,
                stereo: c.stereo,
            })
            .collect(),
        appearance: appearance.clone(),
        jpeg_quality: options.jpeg_quality,
    };
    Ok(Prepared {
        bytes,
        episode_id: episode.started.episode_id,
        period_nanos,
        setup,
        scene,
        robot,
        chunks,
        worlds: episode.worlds,
    })
}
