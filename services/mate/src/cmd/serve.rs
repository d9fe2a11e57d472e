//! The service subcommands: each loads its config (`--config`, unknown keys refused), lets the
//! flags override it, and runs the service through [`args::serve`].

use super::args::{self, MeshArgs};
use clap::Args;
use mate_gateway::console::access::OperatorToken;
use mate_gateway::operator::Operator;
use mate_mesh::Mode;
use std::path::PathBuf;

/// `--health-listen`, the same on every service.
#[derive(Args)]
pub struct HealthArgs {
    /// Serve the health probes on ADDR, e.g. 0.0.0.0:8081: `GET /livez` and `GET /readyz`,
    /// 200 or 503 with a JSON body, from the service's own state. Port 0 takes a free port,
    /// logged as `health endpoint on http://ADDR` [default: the config file's `health_listen`,
    /// else no endpoint].
    #[arg(long, value_name = "ADDR")]
    health_listen: Option<String>,
}

impl HealthArgs {
    /// The flag's address, else the config file's.
    fn or(self, configured: Option<String>) -> Option<String> {
        self.health_listen.or(configured)
    }
}

/// `mate authority`.
#[derive(Args)]
pub struct Authority {
    #[command(flatten)]
    mesh: MeshArgs,
    #[command(flatten)]
    health: HealthArgs,
    /// TOML config (mate_authority::AuthorityConfig); flags override it.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Scene the authority starts with (a name under sim-scenes/).
    #[arg(long)]
    task: Option<String>,
}

impl Authority {
    pub async fn run(self) -> anyhow::Result<()> {
        let mut cfg: mate_authority::AuthorityConfig = args::load_config(self.config.as_deref())?;
        cfg.health_listen = self.health.or(cfg.health_listen);
        cfg.session = self.mesh.session_or(&cfg.session);
        cfg.mesh = self.mesh.over(cfg.mesh);
        if let Some(task) = self.task {
            cfg.task = task;
        }
        let mesh = cfg.mesh.clone();
        args::serve("authority", &mesh, |session, shutdown| {
            mate_authority::run(cfg, session, shutdown)
        })
        .await
    }
}

/// `mate gateway`.
#[derive(Args)]
pub struct Gateway {
    #[command(flatten)]
    mesh: MeshArgs,
    #[command(flatten)]
    health: HealthArgs,
    /// TOML config (mate_gateway::GatewayConfig); flags override it.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Robot to claim [default: the config file's, else 0].
    #[arg(long)]
    robot: Option<u32>,
    /// Operator device id, unique in the session [default: `<source>-<robot>`].
    #[arg(long)]
    device: Option<String>,
    /// Seed of the scripted operator [default: the config file's, else 0].
    #[arg(long)]
    seed: Option<u64>,
    /// Serve the operator console and drive from it: on 127.0.0.1:8080 when bare, else on ADDR.
    /// An address beyond loopback (e.g. 0.0.0.0:8443 for a headset, with --console-cert) is
    /// logged as a warning. The page's URL, with a fresh operator token, is printed on stdout.
    #[arg(
        long,
        value_name = "ADDR",
        num_args = 0..=1,
        default_missing_value = mate_gateway::console::DEFAULT_BIND,
        conflicts_with_all = ["replay", "kinematic"]
    )]
    console: Option<String>,
    /// Read the operator token from this file instead of generating one (16 to 256 characters
    /// of A-Z a-z 0-9 . _ ~ -); the printed URL then leaves it out.
    #[arg(long, value_name = "FILE", requires = "console")]
    console_token_file: Option<PathBuf>,
    /// Serve the console over HTTPS with this certificate chain (PEM; needs --console-key).
    #[arg(long, value_name = "PEM", requires = "console_key")]
    console_cert: Option<PathBuf>,
    /// The certificate's private key (PEM).
    #[arg(long, value_name = "PEM", requires = "console_cert")]
    console_key: Option<PathBuf>,
    /// Replay this robot's commands from an episode file.
    #[arg(long, value_name = "MCAP")]
    replay: Option<PathBuf>,
    /// Replay this robot's recorded states from an episode file, imposed tick by tick
    /// (kinematic replay: the robot moves exactly as recorded).
    #[arg(long, value_name = "MCAP", conflicts_with = "replay")]
    kinematic: Option<PathBuf>,
    /// Copies of each command, one per command lane: behind a site router made by `mate acl`
    /// (one link per lane to the core) use 3, so that a command is late only when all three
    /// links stall at once; 1 on a LAN [default: the config file's, else 1].
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=3))]
    command_copies: Option<u8>,
}

impl Gateway {
    pub async fn run(self) -> anyhow::Result<()> {
        let mut cfg: mate_gateway::GatewayConfig = args::load_config(self.config.as_deref())?;
        cfg.health_listen = self.health.or(cfg.health_listen);
        let (started_tx, started_rx) = tokio::sync::oneshot::channel();
        let operator = match (self.console, self.replay, self.kinematic) {
            (Some(bind), _, _) => Operator::Console {
                bind,
                tls: self
                    .console_cert
                    .zip(self.console_key)
                    .map(|(cert, key)| mate_gateway::console::TlsFiles { cert, key }),
                token: match &self.console_token_file {
                    Some(file) => OperatorToken::from_file(file)?,
                    None => OperatorToken::random()?,
                },
                started: Some(started_tx),
            },
            (None, Some(file), _) => Operator::Replay(file),
            (None, None, Some(file)) => Operator::Kinematic(file),
            (None, None, None) => Operator::Build(mate::operators::scripted()),
        };
        cfg.session = self.mesh.session_or(&cfg.session);
        cfg.mesh = self.mesh.over(cfg.mesh);
        cfg.robot = self.robot.unwrap_or(cfg.robot);
        cfg.seed = self.seed.unwrap_or(cfg.seed);
        cfg.command_copies = self.command_copies.unwrap_or(cfg.command_copies);
        cfg.operator = operator.kind().into();
        cfg.device_id = self
            .device
            .unwrap_or_else(|| format!("{}-{}", operator.kind(), cfg.robot));
        // The operator opens this URL; stdout, not the log, so it shows whatever MATE_LOG says.
        tokio::spawn(async move {
            if let Ok(started) = started_rx.await {
                println!("operator console: {}", started.url);
            }
        });
        let mesh = cfg.mesh.clone();
        args::serve("gateway", &mesh, |session, shutdown| async move {
            let report = mate_gateway::run(cfg, operator, session, shutdown).await?;
            tracing::info!(?report, "gateway stopped");
            Ok::<_, mate_gateway::GatewayError>(())
        })
        .await
    }
}

/// `mate recorder`.
#[derive(Args)]
pub struct Recorder {
    #[command(flatten)]
    mesh: MeshArgs,
    #[command(flatten)]
    health: HealthArgs,
    /// TOML config (mate_recorder::RecorderConfig); flags override it.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Recording folder [default: the config file's, else `episodes`].
    #[arg(long)]
    out: Option<PathBuf>,
}

impl Recorder {
    pub async fn run(self) -> anyhow::Result<()> {
        let mut cfg: mate_recorder::RecorderConfig = args::load_config(self.config.as_deref())?;
        cfg.health_listen = self.health.or(cfg.health_listen);
        cfg.session = self.mesh.session_or(&cfg.session);
        cfg.mesh = self.mesh.over(cfg.mesh);
        if let Some(out) = self.out {
            cfg.out_dir = out;
        }
        let mesh = cfg.mesh.clone();
        args::serve("recorder", &mesh, |session, shutdown| {
            mate_recorder::run(cfg, session, shutdown)
        })
        .await
    }
}

/// `mate renderer`.
#[derive(Args)]
pub struct Renderer {
    #[command(flatten)]
    mesh: MeshArgs,
    #[command(flatten)]
    health: HealthArgs,
    /// Worker id, unique in the pool [default: the config file's, else `renderer-0`].
    #[arg(long)]
    id: Option<String>,
    /// TOML config (mate_renderer::RendererConfig: fps, stereo rig, JPEG quality); flags
    /// override it.
    #[arg(long)]
    config: Option<PathBuf>,
}

impl Renderer {
    pub async fn run(self) -> anyhow::Result<()> {
        let mut cfg: mate_renderer::RendererConfig = args::load_config(self.config.as_deref())?;
        cfg.health_listen = self.health.or(cfg.health_listen);
        cfg.session = self.mesh.session_or(&cfg.session);
        cfg.mesh = self.mesh.over(cfg.mesh);
        if let Some(id) = self.id {
            cfg.id = id;
        }
        let mesh = cfg.mesh.clone();
        args::serve("renderer", &mesh, |session, shutdown| {
            mate_renderer::run(cfg, session, shutdown)
        })
        .await
    }
}

/// `mate eais-worker`.
#[derive(Args)]
pub struct EaisWorker {
    #[command(flatten)]
    mesh: MeshArgs,
    #[command(flatten)]
    health: HealthArgs,
    /// TOML config (mate_eais_worker::EaisWorkerConfig); flags override it.
    #[arg(long)]
    config: Option<PathBuf>,
}

impl EaisWorker {
    pub async fn run(self) -> anyhow::Result<()> {
        let mut cfg: mate_eais_worker::EaisWorkerConfig =
            args::load_config(self.config.as_deref())?;
        cfg.health_listen = self.health.or(cfg.health_listen);
        cfg.session = self.mesh.session_or(&cfg.session);
        cfg.mesh = self.mesh.over(cfg.mesh);
        let mesh = cfg.mesh.clone();
        args::serve("eais-worker", &mesh, |session, shutdown| {
            mate_eais_worker::run(cfg, session, shutdown)
        })
        .await
    }
}

/// `mate router`.
#[derive(Args)]
pub struct Router {
    #[command(flatten)]
    mesh: MeshArgs,
}

impl Router {
    pub async fn run(self) -> anyhow::Result<()> {
        let mut mesh = self.mesh.config();
        mesh.mode = Mode::Router;
        let listen = mesh.listen.clone();
        args::serve("router", &mesh, |session, shutdown| async move {
            tracing::info!(?listen, "router up");
            shutdown.wait().await;
            session.close().await.map_err(|e| anyhow::anyhow!("{e}"))
        })
        .await
    }
}
