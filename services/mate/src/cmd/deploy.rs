//! Deployment: `mate acl` (the routers' TLS + access-control configs with their message size
//! and rate limits, `mate-deploy-policy`) and `mate probe` (what an identity must not be able
//! to do).

use super::args::{self, MeshArgs};
use clap::Args;
use mate_deploy_policy::limits;
use serde::Serialize;
use std::path::PathBuf;

/// `mate acl`.
#[derive(Args)]
pub struct Acl {
    /// The assignment (deploy/config/assignment.toml).
    #[arg(long)]
    assignment: PathBuf,
    /// Folder holding the certificates where the configs are used (e.g. /tls in containers).
    #[arg(long, default_value = "/tls")]
    tls_dir: String,
    /// Output folder.
    #[arg(long, required_unless_present = "print_limits")]
    out: Option<PathBuf>,
    /// Only print the message size and rate limits every generated config carries.
    #[arg(long)]
    print_limits: bool,
    /// Print JSON (the limits with --print-limits; else the files written) instead of text.
    #[arg(long)]
    json: bool,
}

/// What `mate acl --print-limits --json` prints: the per-link bound of each side of the WAN,
/// every per-key size limit and every gateway query rate.
#[derive(Serialize)]
struct LimitsJson {
    /// `transport/link/rx/max_message_size` of the core router and its clients (bytes).
    core_max_message_size_bytes: usize,
    /// The same of the site routers and the gateways (bytes).
    site_max_message_size_bytes: usize,
    size_limits: Vec<limits::SizeLimit>,
    query_rates: Vec<limits::QueryRate>,
}

impl Acl {
    pub fn run(self) -> anyhow::Result<()> {
        let assignment = mate_deploy_policy::Assignment::load(&self.assignment)?;
        if self.print_limits {
            if self.json {
                let keys = mate_keyspace::Keys::new(&assignment.session)?;
                let shown = LimitsJson {
                    core_max_message_size_bytes: limits::Side::Core.max_message_size(),
                    site_max_message_size_bytes: limits::Side::Site.max_message_size(),
                    size_limits: limits::size_limits(&keys),
                    query_rates: limits::gateway_query_rates(&keys),
                };
                println!("{}", serde_json::to_string_pretty(&shown)?);
            } else {
                print!("{}", limits::describe(&assignment)?);
            }
            return Ok(());
        }
        let Some(out) = self.out else {
            anyhow::bail!("--out is required");
        };
        let written = mate_deploy_policy::write(&assignment, &self.tls_dir, &out)?;
        if self.json {
            println!(
                "{}",
                serde_json::to_string_pretty(&serde_json::json!({ "written": written }))?
            );
        } else {
            for path in written {
                println!("{}", path.display());
            }
        }
        Ok(())
    }
}

/// `mate probe`.
#[derive(Args)]
pub struct Probe {
    #[command(flatten)]
    mesh: MeshArgs,
    /// The robot this identity may drive.
    #[arg(long, default_value_t = 0)]
    own_robot: u32,
    /// A robot it must not claim, drive or read.
    #[arg(long, default_value_t = 1)]
    other_robot: u32,
    /// A session it must not reach.
    #[arg(long, default_value = "other")]
    other_session: String,
    /// Device id of the claim attempts.
    #[arg(long, default_value = "probe")]
    device: String,
    /// How long to try (s); with no mesh to reach, the probe fails after this long.
    #[arg(long, default_value_t = 4.0, value_parser = args::secs)]
    secs: f64,
    /// Only publish ticks into the other session (run with a trusted identity).
    #[arg(long)]
    publish_other_session: bool,
    /// Only count what arrives (run with a trusted identity).
    #[arg(long)]
    listen_only: bool,
    /// Print the report as one line of JSON instead of text.
    #[arg(long)]
    json: bool,
}

impl Probe {
    pub async fn run(self) -> anyhow::Result<()> {
        args::init_tracing("warn");
        let session = self.mesh.open().await?;
        let request = mate::probe::ProbeRequest {
            session: self.mesh.session(),
            own_robot: self.own_robot,
            other_robot: self.other_robot,
            other_session: self.other_session,
            device_id: self.device,
            secs: self.secs,
            publish_other_session: self.publish_other_session,
            listen_only: self.listen_only,
        };
        let report = mate::probe::run(&session, &request).await?;
        let _ = session.close().await;
        if self.json {
            // One line: the container tests take the last line that starts with `{`.
            println!("{}", serde_json::to_string(&report)?);
        } else {
            print!("{report}");
        }
        // A probe that heard nothing proves nothing: its refusals could be a missing mesh.
        if let Some(why) = report.unconnected(&request) {
            anyhow::bail!("{why}");
        }
        Ok(())
    }
}
