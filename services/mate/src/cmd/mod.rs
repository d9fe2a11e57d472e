//! The subcommands, grouped by what they wire: the services (`serve`), episodes on a mesh
//! (`episode`), recorded files (`files`), training export (`export`), offline re-rendering (`render`), deployment
//! (`deploy`), policy evaluation (`eval`), benchmarks (`bench`), the catalog of tasks and robots (`catalog`) and the fuzz
//! targets (`fuzz`); `progress` draws their progress bars.

mod args;
mod bench;
mod catalog;
mod deploy;
mod episode;
mod eval;
mod export;
mod files;
mod foxglove;
mod fuzz;
mod progress;
mod render;
mod report;
mod serve;

use clap::Subcommand;

/// Every subcommand of `mate`.
#[derive(Subcommand)]
pub enum Command {
    /// Run a scripted two-robot episode on the embedded mesh and record it.
    Demo(episode::Demo),
    /// Run the whole mesh in one process until Ctrl-C (listen with --listen to let others join).
    Up(episode::Up),
    /// Start one episode on a running mesh and wait until it is recorded.
    Episode(episode::Episode),
    /// Show a running session in Foxglove, live: its keys and their Foxglove views served
    /// through Foxglove's WebSocket server (the same channels as a recording).
    Foxglove(foxglove::Foxglove),
    /// The physics authority.
    Authority(serve::Authority),
    /// An operator gateway driving one robot: scripted (default), from the operator console
    /// (--console), or replaying a recorded robot's commands (--replay).
    Gateway(serve::Gateway),
    /// The recorder.
    Recorder(serve::Recorder),
    /// A renderer worker.
    Renderer(serve::Renderer),
    /// The EAIS worker.
    EaisWorker(serve::EaisWorker),
    /// A Zenoh router (for sites that connect as clients).
    Router(serve::Router),
    /// Generate the routers' TLS + access-control configs (and one client config per identity)
    /// from the operator → robot assignment.
    Acl(deploy::Acl),
    /// Try what an identity must not be able to do (claim, drive, read another robot or
    /// session); prints a JSON report.
    Probe(deploy::Probe),
    /// Print what an episode file holds.
    Inspect(files::Inspect),
    /// Check the integrity and tick coverage of an episode's file(s); exit 1 if not OK.
    Verify(files::Verify),
    /// Re-render a recorded episode's world states through new cameras (and colours) into a
    /// new MCAP file with the new camera channels.
    Render(render::Render),
    /// Re-run a recorded episode's applied commands and compare every world state byte for byte.
    Replay(files::Replay),
    /// Rewrite an episode file cut short by a crash into a complete file.
    Recover(files::Recover),
    /// Compute the EAIS sampling manifest of recorded episodes.
    Eais(files::Eais),
    /// Export recorded episodes as a training dataset (LeRobot v2.1 / v3.0, GR00T modality).
    Export(export::Export),
    /// Draw recorded episodes as self-contained HTML pages: one episode (stage timeline,
    /// contacts and grasps, command age and status, base paths, EAIS weights), or a folder's
    /// index (success per task, episode lengths, collection efficiency) with a page per episode.
    Report(report::Report),
    /// Evaluate a policy by the paper's protocol: trials through the policy protocol, the
    /// partner scripted or replaying recorded episodes; success per stage and full horizon,
    /// time of successful trials, failure reasons (report.json, trials.csv, success.svg).
    Eval(eval::Eval),
    /// Benchmarks of the mesh against raw baselines measured in the same run.
    Bench(bench::Bench),
    /// List the tasks (scene files): roles, instructions, objects, stages, success condition.
    Tasks(catalog::Tasks),
    /// Robot files: `mate robot urdf <file>` writes one as URDF.
    Robot(catalog::Robot),
    /// Run the fuzz targets (hostile commands, claims, episode control, render leases, scene
    /// files) in-process; prints per target inputs, panics, NaN in the world and time.
    Fuzz(fuzz::Fuzz),
}

impl Command {
    /// Runs the subcommand.
    pub async fn run(self) -> anyhow::Result<()> {
        match self {
            Command::Demo(c) => c.run().await,
            Command::Up(c) => c.run().await,
            Command::Episode(c) => c.run().await,
            Command::Foxglove(c) => c.run().await,
            Command::Authority(c) => c.run().await,
            Command::Gateway(c) => c.run().await,
            Command::Recorder(c) => c.run().await,
            Command::Renderer(c) => c.run().await,
            Command::EaisWorker(c) => c.run().await,
            Command::Router(c) => c.run().await,
            Command::Acl(c) => c.run(),
            Command::Probe(c) => c.run().await,
            Command::Inspect(c) => c.run(),
            Command::Verify(c) => c.run(),
            Command::Render(c) => c.run().await,
            Command::Replay(c) => c.run(),
            Command::Recover(c) => c.run(),
            Command::Eais(c) => c.run(),
            Command::Export(c) => c.run(),
            Command::Report(c) => c.run(),
            Command::Eval(c) => c.run().await,
            Command::Bench(c) => c.run().await,
            Command::Tasks(c) => c.run(),
            Command::Robot(c) => c.run(),
            Command::Fuzz(c) => c.run(),
        }
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    /// Every subcommand without an about and every argument without help, by path.
    fn undocumented(command: &clap::Command, path: &str, gaps: &mut Vec<String>) {
        for arg in command.get_arguments() {
            // clap's own --help and --version carry clap's text.
            if matches!(arg.get_id().as_str(), "help" | "version") {
                continue;
            }
            if arg.get_help().is_none() && arg.get_long_help().is_none() {
                gaps.push(format!("`{path}` argument `{}` has no help", arg.get_id()));
            }
        }
        for sub in command.get_subcommands() {
            let path = format!("{path} {}", sub.get_name());
            if sub.get_about().is_none() && sub.get_long_about().is_none() {
                gaps.push(format!("`{path}` has no about"));
            }
            undocumented(sub, &path, gaps);
        }
    }

    #[test]
    fn every_subcommand_and_flag_has_help() {
        let mut command = crate::Cli::command();
        command.build();
        let mut gaps = Vec::new();
        undocumented(&command, "mate", &mut gaps);
        assert!(gaps.is_empty(), "undocumented:\n{}", gaps.join("\n"));
    }

    #[test]
    fn the_command_tree_is_consistent() {
        crate::Cli::command().debug_assert();
    }

    #[test]
    fn the_walk_finds_a_missing_help() {
        // The check above must be able to fail: a command with one bare argument is reported.
        let bare = clap::Command::new("t")
            .about("a test")
            .arg(clap::Arg::new("bare").long("bare"))
            .subcommand(clap::Command::new("inner"));
        let mut gaps = Vec::new();
        undocumented(&bare, "t", &mut gaps);
        assert_eq!(
            gaps,
            ["`t` argument `bare` has no help", "`t inner` has no about"]
        );
    }
}
