//! The output file of a re-render: every message of the input except the channels the new
//! cameras replace, then the new camera frames in (tick, camera, robot) order, each stream with
//! its calibration at its first frame. Everything in it is a function of the input, the cameras
//! and the frames: no wall time, no worker id.

use super::{CamerasFile, FrameJob, RerenderError};
use crate::offline::RenderedFrame;
use mate_proto::v1;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The `CameraFrame` of a rendered frame, encoded: the same whoever rendered it.
pub(super) fn camera_frame_bytes(frame: &RenderedFrame, cameras: &CamerasFile) -> Vec<u8> {
    mate_codec::encode(&v1::CameraFrame {
        tick: frame.job.tick,
        robot_index: frame.job.robot,
        camera: cameras.cameras[frame.job.camera].name.clone(),
        format: "jpeg".into(),
        width: frame.width_px,
        height: frame.height_px,
        data: frame.jpeg.clone(),
        // Not the worker's id: the output must not depend on who rendered.
        renderer_id: "mate-render".into(),
    })
}

/// The calibration of camera `spec` of robot `robot`, as its stream's first message.
fn calibration(robot: u32, spec: &super::CameraSpec, fps: f64) -> v1::CameraCalibration {
    let k = spec.stereo.intrinsics();
    v1::CameraCalibration {
        robot_index: robot,
        camera: spec.name.clone(),
        eye_width_px: spec.stereo.width_px,
        eye_height_px: spec.stereo.height_px,
        fx_px: k.fx_px,
        fy_px: k.fy_px,
        cx_px: k.cx_px,
        cy_px: k.cy_px,
        baseline_m: spec.stereo.baseline_m,
        frame: spec.mount.clone(),
        near_m: spec.stereo.near_m,
        far_m: spec.stereo.far_m,
        fps,
    }
}

/// Writes `output` (which must not exist) from the input's bytes and the encoded frames.
pub(super) fn write_output(
    input: &[u8],
    output: &Path,
    cameras: &CamerasFile,
    period_nanos: u64,
    frames: &BTreeMap<FrameJob, Vec<u8>>,
) -> Result<(), RerenderError> {
    let file = std::fs::File::options()
        .write(true)
        .create_new(true)
        .open(output)
        .map_err(|source| RerenderError::Create {
            path: output.to_owned(),
            source,
        })?;
    write_mcap(file, input, cameras, period_nanos, frames).map_err(|source| RerenderError::Write {
        path: output.to_owned(),
        source,
    })
}

fn write_mcap(
    file: std::fs::File,
    input: &[u8],
    cameras: &CamerasFile,
    period_nanos: u64,
    frames: &BTreeMap<FrameJob, Vec<u8>>,
) -> Result<(), mcap::McapError> {
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile("mate")
        .create(std::io::BufWriter::new(file))?;
    let topic = |r: u32, name: &str| format!("/robot/{r}/camera/{name}");
    let calibration_topic = |r: u32, name: &str| format!("/robot/{r}/calibration/{name}");
    let robots: BTreeSet<u32> = frames.keys().map(|j| j.robot).collect();
    let replaced: BTreeSet<String> = cameras
        .cameras
        .iter()
        .flat_map(|c| {
            robots
                .iter()
                .flat_map(|r| [topic(*r, &c.name), calibration_topic(*r, &c.name)])
        })
        .collect();
    let stream = mcap::MessageStream::new_with_options(
        input,
        enumset::enum_set!(mcap::read::Options::IgnoreEndMagic),
    )?;
    for message in stream {
        // A file cut short by a crash ends at its last whole message.
        let Ok(message) = message else { break };
        if !replaced.contains(&message.channel.topic) {
            writer.write(&message)?;
        }
    }
    let frame_schema = writer.add_schema(
        "mate.v1.CameraFrame",
        "protobuf",
        mate_proto::FILE_DESCRIPTOR_SET,
    )?;
    let calibration_schema = writer.add_schema(
        "mate.v1.CameraCalibration",
        "protobuf",
        mate_proto::FILE_DESCRIPTOR_SET,
    )?;
    let mut channels: BTreeMap<(u32, usize), (u16, u32)> = BTreeMap::new();
    for (job, payload) in frames {
        let spec = &cameras.cameras[job.camera];
        let log_time = job.tick * period_nanos;
        let entry = match channels.entry((job.robot, job.camera)) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(slot) => {
                let id = writer.add_channel(
                    frame_schema,
                    &topic(job.robot, &spec.name),
                    "protobuf",
                    &BTreeMap::new(),
                )?;
                // The calibration, once, at the stream's first frame.
                let cal_id = writer.add_channel(
                    calibration_schema,
                    &calibration_topic(job.robot, &spec.name),
                    "protobuf",
                    &BTreeMap::new(),
                )?;
                writer.write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id: cal_id,
                        sequence: 1,
                        log_time,
                        publish_time: log_time,
                    },
                    &mate_codec::encode(&calibration(job.robot, spec, cameras.fps)),
                )?;
                slot.insert((id, 0))
            }
        };
        entry.1 += 1;
        writer.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: entry.0,
                sequence: entry.1,
                log_time,
                // Sim time, not wall time: the file must not depend on when it was rendered.
                publish_time: log_time,
            },
            payload,
        )?;
    }
    writer.write_metadata(&mcap::records::Metadata {
        name: "mate.rerender".into(),
        metadata: BTreeMap::from([
            ("cameras".to_owned(), format!("{cameras:?}")),
            ("frames".to_owned(), frames.len().to_string()),
        ]),
    })?;
    writer.finish()?;
    Ok(())
}
