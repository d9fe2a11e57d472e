//! Latency figures of `mate bench`: raw Zenoh put → subscriber over loopback TCP (the transport
//! floor) and command → applied in a lockstep episode whose gateways are on another session.

use super::{median, percentile, tempdir};
use crate::inproc::{InProcessMesh, MeshPlan};
use crate::orchestrate::{EpisodeRequest, run_episode};
use anyhow::Context;
use mate_keyspace::Keys;
use mate_mesh::{MeshConfig, wall_nanos};
use mate_proto::v1;
use std::time::Duration;

/// Two sessions joined over loopback TCP.
async fn session_pair() -> anyhow::Result<(mate_mesh::Session, mate_mesh::Session)> {
    let endpoint = crate::inproc::loopback_endpoint()?;
    let a = MeshConfig::loopback(&[&endpoint], &[]).open().await?;
    let b = MeshConfig::loopback(&[], &[&endpoint]).open().await?;
    // Let the link and declarations settle.
    tokio::time::sleep(Duration::from_millis(300)).await;
    Ok((a, b))
}

/// One-way latency (µs) of `samples` 512 B puts, one in flight at a time.
pub(super) async fn raw_latency(samples: usize) -> anyhow::Result<(f64, f64)> {
    let (a, b) = session_pair().await?;
    let (tx, mut rx) = tokio::sync::mpsc::channel::<u64>(4);
    let _sub = b
        .declare_subscriber("mate/bench/raw")
        .callback(move |sample| {
            let now = wall_nanos();
            let bytes = sample.payload().to_bytes();
            let mut sent = [0u8; 8];
            sent.copy_from_slice(&bytes[..8]);
            let _ = tx.try_send(now.saturating_sub(u64::from_le_bytes(sent)));
        })
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let publisher = a
        .declare_publisher("mate/bench/raw")
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .reliability(zenoh::qos::Reliability::Reliable)
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    tokio::time::sleep(Duration::from_millis(200)).await;
    let mut lat = Vec::with_capacity(samples);
    for _ in 0..samples {
        let mut payload = vec![0u8; 512];
        payload[..8].copy_from_slice(&wall_nanos().to_le_bytes());
        publisher
            .put(payload)
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let one = tokio::time::timeout(Duration::from_secs(2), rx.recv())
            .await
            .context("raw sample lost")?
            .context("closed")?;
        lat.push(one as f64 / 1e3);
    }
    let _ = a.close().await;
    let _ = b.close().await;
    Ok((
        percentile(&mut lat.clone(), 0.5),
        percentile(&mut lat, 0.99),
    ))
}

/// Command ages (µs, p50 and p99 over both robots) of a lockstep episode with remote gateways.
pub(super) async fn command_latency(ticks: u64) -> anyhow::Result<(f64, f64)> {
    let (a, b) = session_pair().await?;
    let out = tempdir()?;
    let session = "bench".to_owned();
    let here = MeshPlan {
        session: session.clone(),
        task: "open-floor".into(),
        out_dir: Some(out.clone()),
        gateways: vec![],
        seed: 1,
        renderers: 0,
        eais: false,
    };
    let remote = MeshPlan {
        gateways: vec![0, 1],
        out_dir: None,
        ..here.clone()
    };
    let mesh_a = InProcessMesh::start(&a, &here);
    let mesh_b = InProcessMesh::start_gateways(&b, &remote);
    let keys = Keys::new(&session)?;
    let request = EpisodeRequest {
        task: String::new(),
        seed: 1,
        ticks,
        mode: v1::TickMode::Lockstep,
        gateways: 2,
        wait_manifest: false,
        tags: Vec::new(),
    };
    let result = run_episode(&a, &keys, &request).await?;
    mesh_b.stop().await?;
    mesh_a.stop().await?;
    let _ = std::fs::remove_dir_all(&out);
    let _ = a.close().await;
    let _ = b.close().await;
    let p50 = median(
        &mut result
            .ended
            .command_stats
            .iter()
            .map(|s| s.age_p50_nanos as f64 / 1e3)
            .collect::<Vec<_>>(),
    );
    let p99 = result
        .ended
        .command_stats
        .iter()
        .map(|s| s.age_p99_nanos as f64 / 1e3)
        .fold(0.0, f64::max);
    Ok((p50, p99))
}
