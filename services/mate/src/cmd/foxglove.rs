//! `mate foxglove`: a running session in Foxglove, live (`mate_foxglove_bridge::live`).

use super::args::{self, MeshArgs};
use clap::Args;
use mate_foxglove_bridge::live::{self, BridgeConfig};
use std::net::SocketAddr;

/// `mate foxglove`.
#[derive(Args)]
pub struct Foxglove {
    #[command(flatten)]
    mesh: MeshArgs,
    /// Address of the Foxglove WebSocket server (open it in Foxglove: "Open connection",
    /// Foxglove WebSocket, ws://ADDRESS); port 0 takes any free port. The address is printed.
    #[arg(long, default_value = "127.0.0.1:8765")]
    bind: SocketAddr,
}

impl Foxglove {
    pub async fn run(self) -> anyhow::Result<()> {
        let config = BridgeConfig {
            session: self.mesh.session(),
            host: self.bind.ip().to_string(),
            port: self.bind.port(),
        };
        let mesh = self.mesh.config();
        args::serve("foxglove", &mesh, |session, shutdown| async move {
            let bridge = live::start(&config, session, shutdown).await?;
            println!(
                "foxglove bridge: ws://{}:{} (session {})",
                config.host,
                bridge.port(),
                config.session
            );
            let counts = bridge.finished().await;
            tracing::info!(?counts, "foxglove bridge stopped");
            Ok::<(), anyhow::Error>(())
        })
        .await
    }
}
