//! The whole mesh in one process: every service as a task on one shared Zenoh session.

use mate_authority::AuthorityConfig;
use mate_eais_worker::EaisWorkerConfig;
use mate_gateway::operator::Operator;
use mate_gateway::{GatewayConfig, GatewayReport};
use mate_mesh::Shutdown;
use mate_recorder::RecorderConfig;
use mate_renderer::RendererConfig;
use std::path::PathBuf;
use tokio::task::JoinHandle;

/// A Zenoh TCP endpoint on loopback whose port is free now, for an in-process mesh that other
/// processes (a Python policy, a second session) join.
pub fn loopback_endpoint() -> anyhow::Result<String> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    Ok(format!("tcp/127.0.0.1:{port}"))
}

/// What to run in the process.
#[derive(Debug, Clone)]
pub struct MeshPlan {
    /// Session id.
    pub session: String,
    /// Task (scene) the authority starts with.
    pub task: String,
    /// Recording folder; `None` runs no recorder (and no EAIS worker).
    pub out_dir: Option<PathBuf>,
    /// Scripted gateways to run, one per robot index listed.
    pub gateways: Vec<u32>,
    /// Seed of the scripted operators.
    pub seed: u64,
    /// Renderer workers to run.
    pub renderers: usize,
    /// Whether to run the EAIS worker.
    pub eais: bool,
}

/// The running services.
pub struct InProcessMesh {
    shutdown: Shutdown,
    services: Vec<(&'static str, JoinHandle<anyhow::Result<()>>)>,
    gateways: Vec<JoinHandle<anyhow::Result<GatewayReport>>>,
}

impl InProcessMesh {
    /// Starts the services of `plan` on `session`.
    pub fn start(session: &mate_mesh::Session, plan: &MeshPlan) -> Self {
        Self::start_with(session, plan, |_| {})
    }

    /// [`InProcessMesh::start`] with the authority's settings changed by `tune` (its session
    /// and task are the plan's).
    pub fn start_with(
        session: &mate_mesh::Session,
        plan: &MeshPlan,
        tune: impl FnOnce(&mut AuthorityConfig),
    ) -> Self {
        let mut authority = AuthorityConfig {
            session: plan.session.clone(),
            task: plan.task.clone(),
            ..AuthorityConfig::default()
        };
        tune(&mut authority);
        let shutdown = Shutdown::new();
        let mut services: Vec<(&'static str, JoinHandle<anyhow::Result<()>>)> = Vec::new();
        let (s, d) = (session.clone(), shutdown.clone());
        services.push((
            "authority",
            tokio::spawn(async move { Ok(mate_authority::run(authority, s, d).await?) }),
        ));
        if let Some(out_dir) = &plan.out_dir {
            let recorder = RecorderConfig {
                session: plan.session.clone(),
                out_dir: out_dir.clone(),
                ..RecorderConfig::default()
            };
            let (s, d) = (session.clone(), shutdown.clone());
            services.push((
                "recorder",
                tokio::spawn(async move { Ok(mate_recorder::run(recorder, s, d).await?) }),
            ));
            if plan.eais {
                let eais = EaisWorkerConfig {
                    session: plan.session.clone(),
                    ..EaisWorkerConfig::default()
                };
                let (s, d) = (session.clone(), shutdown.clone());
                services.push((
                    "eais-worker",
                    tokio::spawn(async move { Ok(mate_eais_worker::run(eais, s, d).await?) }),
                ));
            }
        }
        for i in 0..plan.renderers {
            let renderer = RendererConfig {
                session: plan.session.clone(),
                id: format!("renderer-{i}"),
                ..RendererConfig::default()
            };
            let (s, d) = (session.clone(), shutdown.clone());
            services.push((
                "renderer",
                tokio::spawn(async move {
                    // In the all-in-one mesh, a machine without a Vulkan device (no GPU driver,
                    // no Mesa lavapipe) still runs the episode, without camera streams; a
                    // standalone `mate renderer` fails instead.
                    match mate_renderer::run(renderer, s, d).await {
                        Err(mate_renderer::RendererError::Render(why)) => {
                            tracing::warn!(%why, "no camera streams: the renderer cannot render here (install mesa-vulkan-drivers for a CPU Vulkan device)");
                            Ok(())
                        }
                        other => Ok(other?),
                    }
                }),
            ));
        }
        let gateways = spawn_gateways(session, plan, &shutdown);
        Self {
            shutdown,
            services,
            gateways,
        }
    }

    /// Starts only the scripted gateways of `plan` (the operator side of a split mesh).
    pub fn start_gateways(session: &mate_mesh::Session, plan: &MeshPlan) -> Self {
        let shutdown = Shutdown::new();
        let gateways = spawn_gateways(session, plan, &shutdown);
        Self {
            shutdown,
            services: Vec::new(),
            gateways,
        }
    }

    /// The shutdown signal shared by every service.
    pub fn shutdown_signal(&self) -> Shutdown {
        self.shutdown.clone()
    }

    /// Fails fast if a service already stopped with an error (e.g. a refused claim).
    pub fn check(&self) -> anyhow::Result<()> {
        for (name, handle) in &self.services {
            if handle.is_finished() {
                anyhow::bail!("{name} stopped early");
            }
        }
        Ok(())
    }

    /// Drains every service and returns the gateways' reports; the first service error is returned.
    pub async fn stop(self) -> anyhow::Result<Vec<GatewayReport>> {
        self.shutdown.trigger();
        let mut reports = Vec::new();
        let mut first_error = None;
        for handle in self.gateways {
            match handle.await {
                Ok(Ok(report)) => reports.push(report),
                Ok(Err(err)) => {
                    first_error.get_or_insert(err.context("gateway"));
                }
                Err(err) => {
                    first_error.get_or_insert(anyhow::Error::from(err).context("gateway task"));
                }
            }
        }
        for (name, handle) in self.services {
            match handle.await {
                Ok(Ok(())) => {}
                Ok(Err(err)) => {
                    first_error.get_or_insert(err.context(name));
                }
                Err(err) => {
                    first_error.get_or_insert(anyhow::Error::from(err).context(name));
                }
            }
        }
        match first_error {
            Some(err) => Err(err),
            None => Ok(reports),
        }
    }
}

fn spawn_gateways(
    session: &mate_mesh::Session,
    plan: &MeshPlan,
    shutdown: &Shutdown,
) -> Vec<JoinHandle<anyhow::Result<GatewayReport>>> {
    plan.gateways
        .iter()
        .map(|&robot| {
            let config = GatewayConfig {
                session: plan.session.clone(),
                robot,
                device_id: format!("scripted-{robot}"),
                seed: plan.seed,
                ..GatewayConfig::default()
            };
            let (s, d) = (session.clone(), shutdown.clone());
            let operator = Operator::Build(crate::operators::scripted());
            tokio::spawn(async move { Ok(mate_gateway::run(config, operator, s, d).await?) })
        })
        .collect()
}
