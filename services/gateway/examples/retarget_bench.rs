//! Retargeting benchmark: `cargo run -p mate-gateway --example retarget_bench [STEPS]` (the
//! workspace's one profile: dependencies at opt-level 3).
//!
//! Times one retargeting step (XR poses → three frame tasks + posture → Clarabel QP → 78-D
//! command) on a synthetic 50 Hz headset trajectory, and the desktop path, beside the bare IK
//! solve of `mate_kinematics::bench_ik` measured in the same run as the baseline.

use mate_gateway::retarget::{DesktopInput, RetargetConfig, Retargeter, XrFrame, XrPose};
use std::process::ExitCode;
use std::time::Instant;

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn main() -> ExitCode {
    let steps = match std::env::args().nth(1).map(|s| s.parse::<usize>()) {
        None => 3000,
        Some(Ok(n)) => n.max(10),
        Some(Err(e)) => {
            eprintln!("usage: retarget_bench [STEPS]: {e}");
            return ExitCode::FAILURE;
        }
    };
    let mut rt = match Retargeter::new(RetargetConfig::default(), mate_proto::DEFAULT_PERIOD_SECS) {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("retarget_bench: {e}");
            return ExitCode::FAILURE;
        }
    };
    // Hands on 5 cm circles 5 cm above the calibration pose (the G1's default arm posture reaches
    // up and sideways easily; 10 cm down or forward leaves 1-4 cm of error at the limits), the
    // head turning ±0.3 rad.
    let mut xr_us = Vec::with_capacity(steps);
    let mut errors_m = Vec::with_capacity(steps);
    for k in 0..steps {
        let t = k as f64 * mate_proto::DEFAULT_PERIOD_SECS;
        let (s, c) = (t * 2.0).sin_cos();
        let yaw = 0.3 * (0.5 * t).sin();
        let frame = XrFrame {
            head: Some(XrPose {
                p: [0.0, 1.6, 0.0],
                q: [0.0, (yaw / 2.0).sin(), 0.0, (yaw / 2.0).cos()],
            }),
            left: Some(XrPose {
                p: [-0.2 + 0.05 * c, 1.25 + 0.05 * s, -0.35],
                q: [0.0, 0.0, 0.0, 1.0],
            }),
            right: Some(XrPose {
                p: [0.2 + 0.05 * s, 1.25 + 0.05 * c, -0.35],
                q: [0.0, 0.0, 0.0, 1.0],
            }),
            left_grip: s.abs(),
            right_grip: c.abs(),
            base: [0.5, 0.0, 0.1],
        };
        let start = Instant::now();
        let (cmd, report) = rt.xr(&frame);
        xr_us.push(start.elapsed().as_secs_f64() * 1e6);
        std::hint::black_box(cmd);
        if k > 50 {
            errors_m.push(report.left_wrist_error_m.max(report.right_wrist_error_m));
        }
    }
    let mut desktop_us = Vec::with_capacity(steps);
    for k in 0..steps {
        let phase = (k / 50) % 4;
        let input = DesktopInput {
            base: [1.0, 0.0, 0.0],
            right_arm: [
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [-1.0, 0.0, 0.0],
                [0.0, -1.0, 0.0],
            ][phase],
            ..DesktopInput::default()
        };
        let start = Instant::now();
        std::hint::black_box(rt.desktop(&input));
        desktop_us.push(start.elapsed().as_secs_f64() * 1e6);
    }
    let ik = match mate_kinematics::bench_ik(steps) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("bench_ik failed: {e}");
            return ExitCode::FAILURE;
        }
    };
    let (xr50, xr99) = (percentile(&mut xr_us, 0.5), percentile(&mut xr_us, 0.99));
    let (d50, d99) = (
        percentile(&mut desktop_us, 0.5),
        percentile(&mut desktop_us, 0.99),
    );
    let base = ik.waist_and_arms;
    println!("retargeting, {steps} steps each, 17 IK variables (waist + arms):");
    println!(
        "  XR (head + 2 wrists + posture):  p50 {xr50:.1} µs  p99 {xr99:.1} µs  (wrist error after warm-up: p50 {:.1} mm, max {:.1} mm)",
        percentile(&mut errors_m, 0.5) * 1e3,
        percentile(&mut errors_m, 1.0) * 1e3
    );
    println!("  desktop (2 wrists + posture):    p50 {d50:.1} µs  p99 {d99:.1} µs");
    println!(
        "  baseline bench_ik, same run:     p50 {:.1} µs  p99 {:.1} µs  -> XR/baseline p50 ratio {:.2}",
        base.p50_us,
        base.p99_us,
        xr50 / base.p50_us
    );
    println!(
        "  budget: one 50 Hz tick = 20000 µs; XR p99 uses {:.1} % of it",
        xr99 / 200.0
    );
    ExitCode::SUCCESS
}
