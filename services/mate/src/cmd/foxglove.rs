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
    /// On exit print one JSON object (session, address, samples served, derived, refused,
    /// dropped); the address line then goes to stderr so that stdout holds only that object.
    #[arg(long)]
    json: bool,
}

impl Foxglove {
    pub async fn run(self) -> anyhow::Result<()> {
        let config = BridgeConfig {
            session: self.mesh.session(),
            host: self.bind.ip().to_string(),
            port: self.bind.port(),
        };
        let mesh = self.mesh.config();
        let json = self.json;
        args::serve("foxglove", &mesh, |session, shutdown| async move {
            let bridge = live::start(&config, session, shutdown).await?;
            let url = format!("ws://{}:{}", config.host, bridge.port());
            let line = format!("foxglove bridge: {url} (session {})", config.session);
            if json {
                eprintln!("{line}");
            } else {
                println!("{line}");
            }
            let counts = bridge.finished().await;
            tracing::info!(?counts, "foxglove bridge stopped");
            if json {
                let shown = serde_json::json!({
                    "session": config.session,
                    "url": url,
                    "samples": counts.samples,
                    "derived": counts.derived,
                    "refused": counts.refused,
                    "dropped": counts.dropped,
                });
                println!("{}", serde_json::to_string_pretty(&shown)?);
            }
            Ok::<(), anyhow::Error>(())
        })
        .await
    }
}
