//! Prints the IK benchmark: `cargo run --release -p mate-kinematics --example ik_bench [SOLVES]`.

use std::process::ExitCode;

fn main() -> ExitCode {
    let solves = match std::env::args().nth(1).map(|s| s.parse::<usize>()) {
        None => 2000,
        Some(Ok(n)) => n,
        Some(Err(e)) => {
            eprintln!("usage: ik_bench [SOLVES]: {e}");
            return ExitCode::FAILURE;
        }
    };
    match mate_kinematics::bench_ik(solves) {
        Ok(bench) => {
            println!("{bench}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("ik_bench failed: {e}");
            let mut source = std::error::Error::source(&e);
            while let Some(cause) = source {
                eprintln!("  caused by: {cause}");
                source = cause.source();
            }
            ExitCode::FAILURE
        }
    }
}
