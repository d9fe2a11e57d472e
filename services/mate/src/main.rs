//! `mate`: every MATE service as a subcommand, the all-in-one mesh, and the offline tools.

use anyhow::Context;
use clap::{Args, Parser, Subcommand, ValueEnum};
use mate::inproc::{InProcessMesh, MeshPlan};
use mate::orchestrate::{EpisodeRequest, run_episode};
use mate_keyspace::Keys;
use mate_mesh::{MeshConfig, Mode, Shutdown};
use mate_proto::v1;
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "mate",
    version,
    about = "MATE mesh: multi-humanoid collaboration data collection"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// How a process joins the mesh.
#[derive(Args, Clone, Debug)]
struct MeshArgs {
    /// Session id.
    #[arg(long, default_value = "default", global = true)]
    session: String,
    /// Zenoh mode.
    #[arg(long, default_value = "peer")]
    mode: Mode,
    /// Endpoint to connect to (repeatable), e.g. tcp/127.0.0.1:7447.
    #[arg(long)]
    connect: Vec<String>,
    /// Endpoint to listen on (repeatable), e.g. tcp/127.0.0.1:7447.
    #[arg(long)]
    listen: Vec<String>,
    /// Zenoh JSON5 configuration file (TLS, access control).
    #[arg(long)]
    zenoh_config: Option<PathBuf>,
    /// Zenoh config override KEY:VALUE (repeatable), VALUE in JSON5.
    #[arg(long)]
    cfg: Vec<String>,
}

impl MeshArgs {
    fn config(&self) -> MeshConfig {
        MeshConfig {
            mode: self.mode,
            connect: self.connect.clone(),
            listen: self.listen.clone(),
            scouting: false,
            zenoh_config: self.zenoh_config.clone(),
            cfg: self.cfg.clone(),
        }
    }
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum PaceArg {
    Realtime,
    Lockstep,
    Batch,
}

impl From<PaceArg> for v1::TickMode {
    fn from(p: PaceArg) -> Self {
        match p {
            PaceArg::Realtime => v1::TickMode::Realtime,
            PaceArg::Lockstep => v1::TickMode::Lockstep,
            PaceArg::Batch => v1::TickMode::Batch,
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run a scripted two-robot episode on the embedded mesh and record it.
    Demo {
        /// Folder for the episode file (and the EAIS manifest).
        #[arg(long, default_value = "episodes")]
        out: PathBuf,
        /// Seed of the scene randomization and the scripted operators.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Task (a scene under sim-scenes/).
        #[arg(long, default_value = "bottle-handoff")]
        task: String,
        /// Ticks to run (50 per second of sim time); default: the scene's duration (a task ends
        /// earlier on success or failure).
        #[arg(long)]
        ticks: Option<u64>,
        /// Pacing.
        #[arg(long, value_enum, default_value = "lockstep")]
        pace: PaceArg,
    },
    /// Run the whole mesh in one process until Ctrl-C (listen with --listen to let others join).
    Up {
        #[command(flatten)]
        mesh: MeshArgs,
        /// Recording folder.
        #[arg(long, default_value = "episodes")]
        out: PathBuf,
        /// Task the authority starts with.
        #[arg(long, default_value = "open-floor")]
        task: String,
        /// Scripted gateways for these robot indices (e.g. --gateway 0 --gateway 1).
        #[arg(long)]
        gateway: Vec<u32>,
        /// Renderer workers.
        #[arg(long, default_value_t = 1)]
        renderers: usize,
    },
    /// Start one episode on a running mesh and wait until it is recorded.
    Episode {
        #[command(flatten)]
        mesh: MeshArgs,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Task; empty = the authority's.
        #[arg(long, default_value = "")]
        task: String,
        #[arg(long, default_value_t = 500)]
        ticks: u64,
        #[arg(long, value_enum, default_value = "lockstep")]
        pace: PaceArg,
        /// Gateways that must be connected first.
        #[arg(long, default_value_t = 2)]
        gateways: usize,
    },
    /// The physics authority.
    Authority {
        #[command(flatten)]
        mesh: MeshArgs,
        /// TOML config (mate_authority::AuthorityConfig); flags override it.
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long)]
        task: Option<String>,
    },
    /// An operator gateway driving one robot: scripted (default), from the operator console
    /// (--console), or replaying a recorded robot's commands (--replay).
    Gateway {
        #[command(flatten)]
        mesh: MeshArgs,
        #[arg(long)]
        robot: u32,
        #[arg(long)]
        device: Option<String>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Serve the operator console on ADDR (e.g. 127.0.0.1:8080) and drive from it.
        #[arg(long, value_name = "ADDR")]
        console: Option<String>,
        /// Serve the console over HTTPS with this certificate chain (PEM; needs --console-key).
        #[arg(long, value_name = "PEM", requires = "console_key")]
        console_cert: Option<PathBuf>,
        /// The certificate's private key (PEM).
        #[arg(long, value_name = "PEM", requires = "console_cert")]
        console_key: Option<PathBuf>,
        /// Replay this robot's commands from an episode file.
        #[arg(long, value_name = "MCAP")]
        replay: Option<PathBuf>,
        /// Copies of each command, one per command lane: behind a site router made by `mate acl`
        /// (one link per lane to the core) use 3, so that a command is late only when all three
        /// links stall at once; 1 on a LAN.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=3))]
        command_copies: u8,
    },
    /// The recorder.
    Recorder {
        #[command(flatten)]
        mesh: MeshArgs,
        #[arg(long, default_value = "episodes")]
        out: PathBuf,
    },
    /// A renderer worker.
    Renderer {
        #[command(flatten)]
        mesh: MeshArgs,
        #[arg(long, default_value = "renderer-0")]
        id: String,
        /// TOML config (mate_renderer::RendererConfig: fps, stereo rig, JPEG quality); flags
        /// override it.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// The EAIS worker.
    EaisWorker {
        #[command(flatten)]
        mesh: MeshArgs,
    },
    /// A Zenoh router (for sites that connect as clients).
    Router {
        #[command(flatten)]
        mesh: MeshArgs,
    },
    /// Generate the routers' TLS + access-control configs (and one client config per identity)
    /// from the operator → robot assignment.
    Acl {
        /// The assignment (deploy/config/assignment.toml).
        #[arg(long)]
        assignment: PathBuf,
        /// Folder holding the certificates where the configs are used (e.g. /tls in containers).
        #[arg(long, default_value = "/tls")]
        tls_dir: String,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Try what an identity must not be able to do (claim, drive, read another robot or
    /// session); prints a JSON report.
    Probe {
        #[command(flatten)]
        mesh: MeshArgs,
        #[arg(long, default_value_t = 0)]
        own_robot: u32,
        #[arg(long, default_value_t = 1)]
        other_robot: u32,
        #[arg(long, default_value = "other")]
        other_session: String,
        #[arg(long, default_value = "probe")]
        device: String,
        #[arg(long, default_value_t = 4.0)]
        secs: f64,
        /// Only publish ticks into the other session (run with a trusted identity).
        #[arg(long)]
        publish_other_session: bool,
        /// Only count what arrives (run with a trusted identity).
        #[arg(long)]
        listen_only: bool,
    },
    /// Print what an episode file holds.
    Inspect {
        file: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Check the integrity and tick coverage of an episode's file(s); exit 1 if not OK.
    Verify {
        /// The episode's files (the original and any `.rN.mcap` written after a recorder restart).
        #[arg(required = true)]
        files: Vec<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Re-render a recorded episode's world states through new cameras (and colours) into a
    /// new MCAP file with the new camera channels.
    Render {
        /// The episode file.
        file: PathBuf,
        /// The cameras (TOML, see `mate::rerender`).
        #[arg(long)]
        cameras: PathBuf,
        /// Colours (TOML, see `mate_render::Appearance`).
        #[arg(long)]
        appearance: Option<PathBuf>,
        /// Output file (default: `<file stem>.render.mcap` beside it).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Render workers (threads, each with its own renderer); ignored with --pool.
        #[arg(long, default_value_t = 1)]
        workers: usize,
        /// Frames per lease handed to a worker.
        #[arg(long, default_value_t = 30)]
        chunk_frames: usize,
        /// A lease not completed in this time is re-issued (s).
        #[arg(long, default_value_t = 60.0)]
        lease_secs: f64,
        /// Lease the chunks to the renderer pool's `mate renderer` processes of --session over
        /// Zenoh instead of to threads of this process.
        #[arg(long)]
        pool: bool,
        /// With --pool: live workers to wait for before the first lease.
        #[arg(long, default_value_t = 1)]
        min_workers: usize,
        /// With --pool: how long to wait for them, or for any worker when none is left (s).
        #[arg(long, default_value_t = 10.0)]
        wait_secs: f64,
        /// With --pool: leases in flight per worker.
        #[arg(long, default_value_t = 2)]
        leases_per_worker: usize,
        #[command(flatten)]
        mesh: MeshArgs,
    },
    /// Re-run a recorded episode's applied commands and compare every world state byte for byte.
    Replay {
        file: PathBuf,
        /// Compare against the recording (the only mode so far); exit 1 on a mismatch.
        #[arg(long)]
        check: bool,
    },
    /// Rewrite an episode file cut short by a crash into a complete file.
    Recover {
        file: PathBuf,
        /// Output file (default: `<file stem>.recovered.mcap` beside it).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Compute the EAIS sampling manifest of recorded episodes.
    Eais {
        /// Episode files or folders of them.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        #[arg(short, long, default_value = "manifest.json")]
        output: PathBuf,
        /// Also write the uniform-ablation manifest here.
        #[arg(long)]
        uniform: Option<PathBuf>,
    },
    /// Benchmarks of the mesh against raw baselines measured in the same run.
    Bench {
        /// Ticks per episode run (default 500; 150 with --render-pool).
        #[arg(long)]
        ticks: Option<u64>,
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// Only the offline re-render through 1 and 2 renderer processes (and threads), with
        /// episodes of --ticks ticks (150 if not given).
        #[arg(long)]
        render_pool: bool,
        /// With --render-pool: each eye's image size, WxH.
        #[arg(long, default_value = "640x480")]
        image: String,
    },
}

fn init_tracing(default: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_env("MATE_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Makes any panic end the process (exit status 70, EX_SOFTWARE) after the usual report.
///
/// A panic inside one of Zenoh's tasks kills that task only: the router stays up with its
/// routing tables' locks poisoned and routes nothing, so its clients never reconnect elsewhere
/// (seen once at start-up, `hat/peer/pubsub.rs`: deploy/README.md). A router keeps no state
/// worth saving, so it exits and its supervisor (Compose `restart: on-failure`, a Kubernetes
/// Deployment) starts a fresh one.
fn exit_on_panic(what: &'static str) {
    let report = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        report(info);
        eprintln!("{what}: a task panicked; exiting so that the supervisor restarts it clean");
        std::process::exit(70);
    }));
}

/// First Ctrl-C or SIGTERM drains; a second Ctrl-C aborts.
fn drain_on_signals(shutdown: Shutdown) {
    tokio::spawn(async move {
        #[cfg(unix)]
        let mut term =
            match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                Ok(s) => s,
                Err(err) => {
                    tracing::warn!(error = %err, "no SIGTERM handler");
                    return;
                }
            };
        #[cfg(unix)]
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
        #[cfg(not(unix))]
        let _ = tokio::signal::ctrl_c().await;
        tracing::info!("draining; press Ctrl-C again to abort");
        shutdown.trigger();
        let _ = tokio::signal::ctrl_c().await;
        std::process::exit(130);
    });
}

/// Ticks in a scene's planned duration (50 Hz).
fn scene_ticks(task: &str) -> anyhow::Result<u64> {
    let scene = mate_world::load_scene(task).with_context(|| format!("scene `{task}`"))?;
    Ok((scene.scene.duration_secs * 50.0).round() as u64)
}

async fn open(mesh: &MeshArgs) -> anyhow::Result<mate_mesh::Session> {
    mesh.config().open().await.context("cannot join the mesh")
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Demo {
            out,
            seed,
            task,
            ticks,
            pace,
        } => {
            init_tracing("warn");
            let ticks = match ticks {
                Some(ticks) => ticks,
                None => scene_ticks(&task)?,
            };
            let session = MeshConfig::embedded().open().await?;
            let plan = MeshPlan {
                session: "demo".into(),
                task: task.clone(),
                out_dir: Some(out),
                gateways: vec![0, 1],
                seed,
                renderers: 1,
                eais: true,
            };
            let mesh = InProcessMesh::start(&session, &plan);
            drain_on_signals(mesh.shutdown_signal());
            let request = EpisodeRequest {
                task,
                seed,
                ticks,
                mode: pace.into(),
                gateways: 2,
                wait_manifest: true,
            };
            let result = run_episode(&session, &Keys::new("demo")?, &request).await;
            let stopped = mesh.stop().await;
            let result = result?;
            stopped?;
            println!("{result}");
            if !result.closed.complete {
                anyhow::bail!("the recording is incomplete");
            }
        }
        Command::Up {
            mesh,
            out,
            task,
            gateway,
            renderers,
        } => {
            init_tracing("info");
            let session = open(&mesh).await?;
            let plan = MeshPlan {
                session: mesh.session.clone(),
                task,
                out_dir: Some(out),
                gateways: gateway,
                seed: 0,
                renderers,
                eais: true,
            };
            let running = InProcessMesh::start(&session, &plan);
            let shutdown = running.shutdown_signal();
            drain_on_signals(shutdown.clone());
            shutdown.wait().await;
            running.stop().await?;
        }
        Command::Episode {
            mesh,
            seed,
            task,
            ticks,
            pace,
            gateways,
        } => {
            init_tracing("warn");
            let session = open(&mesh).await?;
            let request = EpisodeRequest {
                task,
                seed,
                ticks,
                mode: pace.into(),
                gateways,
                wait_manifest: false,
            };
            let result = run_episode(&session, &Keys::new(&mesh.session)?, &request).await?;
            println!("{result}");
            if !result.closed.complete {
                anyhow::bail!("the recording is incomplete");
            }
        }
        Command::Authority { mesh, config, task } => {
            init_tracing("info");
            let mut cfg: mate_authority::AuthorityConfig = match config {
                Some(path) => toml::from_str(
                    &std::fs::read_to_string(&path)
                        .with_context(|| format!("cannot read {}", path.display()))?,
                )
                .with_context(|| format!("invalid config {}", path.display()))?,
                None => mate_authority::AuthorityConfig::default(),
            };
            cfg.session = mesh.session.clone();
            if let Some(task) = task {
                cfg.task = task;
            }
            let session = open(&mesh).await?;
            let shutdown = Shutdown::new();
            drain_on_signals(shutdown.clone());
            mate_authority::run(cfg, session, shutdown).await?;
        }
        Command::Gateway {
            mesh,
            robot,
            device,
            seed,
            console,
            console_cert,
            console_key,
            replay,
            command_copies,
        } => {
            init_tracing("info");
            let kind = match (&console, &replay) {
                (Some(_), _) => "console",
                (None, Some(_)) => "replay",
                (None, None) => "scripted",
            };
            let cfg = mate_gateway::GatewayConfig {
                session: mesh.session.clone(),
                robot,
                device_id: device.unwrap_or_else(|| format!("{kind}-{robot}")),
                operator: kind.into(),
                seed,
                console_bind: console,
                console_tls: console_cert
                    .zip(console_key)
                    .map(|(cert, key)| mate_gateway::console::TlsFiles { cert, key }),
                replay_file: replay,
                command_copies,
                ..Default::default()
            };
            let session = open(&mesh).await?;
            let shutdown = Shutdown::new();
            drain_on_signals(shutdown.clone());
            let report = mate_gateway::run(cfg, session, shutdown).await?;
            tracing::info!(?report, "gateway stopped");
        }
        Command::Recorder { mesh, out } => {
            init_tracing("info");
            let cfg = mate_recorder::RecorderConfig {
                session: mesh.session.clone(),
                out_dir: out,
                ..Default::default()
            };
            let session = open(&mesh).await?;
            let shutdown = Shutdown::new();
            drain_on_signals(shutdown.clone());
            mate_recorder::run(cfg, session, shutdown).await?;
        }
        Command::Renderer { mesh, id, config } => {
            init_tracing("info");
            let mut cfg: mate_renderer::RendererConfig = match config {
                Some(path) => toml::from_str(
                    &std::fs::read_to_string(&path)
                        .with_context(|| format!("cannot read {}", path.display()))?,
                )
                .with_context(|| format!("invalid config {}", path.display()))?,
                None => Default::default(),
            };
            cfg.session = mesh.session.clone();
            cfg.id = id;
            let session = open(&mesh).await?;
            let shutdown = Shutdown::new();
            drain_on_signals(shutdown.clone());
            mate_renderer::run(cfg, session, shutdown).await?;
        }
        Command::EaisWorker { mesh } => {
            init_tracing("info");
            let cfg = mate_eais_worker::EaisWorkerConfig {
                session: mesh.session.clone(),
                ..Default::default()
            };
            let session = open(&mesh).await?;
            let shutdown = Shutdown::new();
            drain_on_signals(shutdown.clone());
            mate_eais_worker::run(cfg, session, shutdown).await?;
        }
        Command::Router { mut mesh } => {
            init_tracing("info");
            exit_on_panic("router");
            mesh.mode = Mode::Router;
            let session = open(&mesh).await?;
            let shutdown = Shutdown::new();
            drain_on_signals(shutdown.clone());
            tracing::info!(listen = ?mesh.listen, "router up");
            shutdown.wait().await;
            session.close().await.map_err(|e| anyhow::anyhow!("{e}"))?;
        }
        Command::Acl {
            assignment,
            tls_dir,
            out,
        } => {
            let assignment = mate::acl::Assignment::load(&assignment)?;
            for path in mate::acl::write(&assignment, &tls_dir, &out)? {
                println!("{}", path.display());
            }
        }
        Command::Probe {
            mesh,
            own_robot,
            other_robot,
            other_session,
            device,
            secs,
            publish_other_session,
            listen_only,
        } => {
            init_tracing("warn");
            let session = open(&mesh).await?;
            let request = mate::probe::ProbeRequest {
                session: mesh.session.clone(),
                own_robot,
                other_robot,
                other_session,
                device_id: device,
                secs,
                publish_other_session,
                listen_only,
            };
            let report = mate::probe::run(&session, &request).await?;
            println!("{}", serde_json::to_string(&report)?);
        }
        Command::Inspect { file, json } => {
            let inspection = mate::inspect::inspect(&file)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&inspection)?);
            } else {
                print!("{inspection}");
            }
        }
        Command::Verify { files, json } => {
            let verdict = mate::verify::verify(&files)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&verdict)?);
            } else {
                print!("{verdict}");
            }
            if !verdict.ok {
                std::process::exit(1);
            }
        }
        Command::Render {
            file,
            cameras,
            appearance,
            out,
            workers,
            chunk_frames,
            lease_secs,
            pool,
            min_workers,
            wait_secs,
            leases_per_worker,
            mesh,
        } => {
            init_tracing("warn");
            anyhow::ensure!(
                lease_secs.is_finite()
                    && lease_secs > 0.0
                    && wait_secs.is_finite()
                    && wait_secs >= 0.0,
                "--lease-secs must be > 0 and --wait-secs >= 0"
            );
            let read = |p: &PathBuf| {
                std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))
            };
            let cameras = mate::rerender::CamerasFile::from_toml_str(&read(&cameras)?)?;
            let appearance: mate_render::Appearance = match &appearance {
                Some(p) => toml::from_str(&read(p)?).context("not an appearance file")?,
                None => Default::default(),
            };
            let out = out.unwrap_or_else(|| file.with_extension("render.mcap"));
            let options = mate::rerender::RenderOptions {
                workers,
                chunk_frames,
                lease_secs,
                ..Default::default()
            };
            let report = if pool {
                let session = open(&mesh).await?;
                let pool = mate::rerender::PoolOptions {
                    min_workers,
                    wait_secs,
                    leases_per_worker,
                    only_workers: Vec::new(),
                    progress: None,
                };
                let keys = Keys::new(&mesh.session)?;
                let report = mate::rerender::rerender_pool(
                    &session,
                    &keys,
                    &file,
                    &cameras,
                    &appearance,
                    &out,
                    &options,
                    &pool,
                )
                .await;
                let _ = session.close().await;
                report?
            } else {
                // wgpu blocks: the thread mode runs off the async runtime.
                tokio::task::block_in_place(|| {
                    mate::rerender::rerender(&file, &cameras, &appearance, &out, &options)
                })?
            };
            println!("{}", out.display());
            println!("{report}");
        }
        Command::Replay { file, check } => {
            anyhow::ensure!(check, "only `mate replay --check <file>` is implemented");
            let report = mate::replay::replay_check(&file)?;
            println!("{report}");
            if !report.identical() {
                std::process::exit(1);
            }
        }
        Command::Recover { file, out } => {
            let out = out.unwrap_or_else(|| file.with_extension("recovered.mcap"));
            let verdict = mate::verify::recover(&file, &out)?;
            println!("{}", out.display());
            print!("{verdict}");
        }
        Command::Eais {
            inputs,
            output,
            uniform,
        } => {
            let files = mate_eais_worker::episode_files(&inputs)?;
            anyhow::ensure!(!files.is_empty(), "no episode files in {inputs:?}");
            let (eais, flat) = mate_eais_worker::manifest_for_files_with_progress(
                &files,
                &mate_eais::Params::default(),
                |done, total| {
                    // A progress line on stderr, redrawn in place; quiet for tiny datasets.
                    if total >= 20 && (done % 10 == 0 || done == total) {
                        eprint!("\rreading episodes {done}/{total}");
                        if done == total {
                            eprintln!();
                        }
                    }
                },
            )?;
            mate_eais_worker::write_manifest(&output, &eais)?;
            if let Some(path) = uniform {
                mate_eais_worker::write_manifest(&path, &flat)?;
            }
            let windows: usize = eais.episodes.iter().map(|e| e.windows.len()).sum();
            println!(
                "{}: {} episodes, {} robot entries, {} weighted windows",
                output.display(),
                files.len(),
                eais.episodes.len(),
                windows
            );
        }
        Command::Bench {
            ticks,
            repeats,
            render_pool,
            image,
        } => {
            init_tracing("warn");
            if render_pool {
                let (w, h) = image
                    .split_once('x')
                    .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
                    .context("--image must be WxH, e.g. 640x480")?;
                let report = mate::render_bench::run(&mate::render_bench::RenderPoolBench {
                    ticks: ticks.unwrap_or(150),
                    repeats,
                    width_px: w,
                    height_px: h,
                    ..Default::default()
                })
                .await?;
                print!("{report}");
                return Ok(());
            }
            let report = mate::bench::run(&mate::bench::BenchOptions {
                ticks: ticks.unwrap_or(500),
                repeats,
                latency_samples: 2000,
            })
            .await?;
            print!("{report}");
        }
    }
    Ok(())
}
