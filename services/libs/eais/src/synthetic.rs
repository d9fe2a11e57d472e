//! A deterministic generator of realistic joint episodes, for tests and the benchmark.
//!
//! Each episode has two robots and two free objects (6 scene variables). Each robot runs
//! through task cycles: waiting (idle jitter), walking (base motion and a leg gait), reaching
//! (arm joints), grasping (hands close; the contact is acquired with a few flickering frames),
//! carrying (the object follows the robot's base, with rare one-frame contact dropouts),
//! holding, releasing (hands open; the contact is released with flicker) and retracting.
//! Robot `i` handles object `i`; an object that is not carried is exactly at rest (a sleeping
//! body), so its activity is zero. Episode `k` is a pure function of `(seed, k)`: the streaming
//! benchmark regenerates it in each pass instead of holding the dataset.

use std::f64::consts::{PI, TAU};

use mate_rng::SplitMix64;

use crate::signals::{EpisodeSignals, RobotSignals};

/// Robots per synthetic episode.
pub const ROBOTS: usize = 2;
/// Scene variables per synthetic episode (two objects × x, y, z).
pub const SCENE_VARIABLES: usize = 6;

fn episode_rng(seed: u64, k: usize, stream: u64) -> SplitMix64 {
    let mut mix = SplitMix64::new(seed ^ (k as u64).wrapping_mul(0xD1B5_4A32_D192_ED03) ^ stream);
    SplitMix64::new(mix.next_u64())
}

/// The frame count of episode `k`: uniform in `0.6..1.4` times `mean_frames` (at least 1).
pub fn episode_frames(seed: u64, k: usize, mean_frames: usize) -> usize {
    let mut rng = episode_rng(seed, k, 0);
    ((mean_frames as f64 * rng.range(0.6, 1.4)).round() as usize).max(1)
}

/// Episode `k` of the dataset `seed` (its id is `syn-<seed>-<k>`).
pub fn episode(seed: u64, k: usize, mean_frames: usize) -> EpisodeSignals {
    let frames = episode_frames(seed, k, mean_frames);
    let mut scene = vec![vec![0.0; SCENE_VARIABLES]; frames];
    let mut robots = Vec::with_capacity(ROBOTS);
    for robot in 0..ROBOTS {
        let mut rng = episode_rng(seed, k, 1 + robot as u64);
        robots.push(simulate_robot(&mut rng, robot, frames, &mut scene));
    }
    EpisodeSignals {
        episode_id: format!("syn-{seed}-{k:05}"),
        robots,
        scene,
    }
}

/// `episodes` episodes of mean length `mean_frames`, in memory.
pub fn dataset(seed: u64, episodes: usize, mean_frames: usize) -> Vec<EpisodeSignals> {
    (0..episodes)
        .map(|k| episode(seed, k, mean_frames))
        .collect()
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Wait,
    Walk { speed: f64, turn: f64 },
    Reach,
    Grasp,
    Carry { speed: f64, turn: f64 },
    Hold,
    Release,
    Retract,
}

/// The phases of one task cycle with their lengths.
fn cycle(rng: &mut SplitMix64, first: bool) -> Vec<(Phase, usize)> {
    let mut walk = || Phase::Walk {
        speed: rng.range(0.3, 0.8),
        turn: rng.range(-0.6, 0.6),
    };
    let walk1 = walk();
    let walk2 = walk();
    let carry = match walk2 {
        Phase::Walk { speed, turn } => Phase::Carry {
            speed: speed * 0.7,
            turn,
        },
        other => other,
    };
    let wait = if first && rng.chance(0.5) {
        rng.int(150, 400)
    } else {
        rng.int(15, 120)
    };
    let mut out = vec![(Phase::Wait, wait), (walk1, rng.int(60, 220))];
    out.push((Phase::Reach, rng.int(40, 90)));
    out.push((Phase::Grasp, rng.int(25, 45)));
    if rng.chance(0.3) {
        out.push((Phase::Hold, rng.int(30, 150)));
    }
    out.push((carry, rng.int(60, 240)));
    if rng.chance(0.4) {
        out.push((Phase::Hold, rng.int(20, 100)));
    }
    out.push((Phase::Release, rng.int(25, 45)));
    out.push((Phase::Retract, rng.int(40, 80)));
    out
}

fn smoothstep(p: f64) -> f64 {
    let p = p.clamp(0.0, 1.0);
    p * p * (3.0 - 2.0 * p)
}

const ARMS: std::ops::Range<usize> = 15..29;
const LEGS: std::ops::Range<usize> = 0..12;
const HAND_CLOSED: f64 = 1.1;
const TABLE_Z: f64 = 0.75;

fn wrap_angle(yaw: f64) -> f64 {
    let w = yaw.rem_euclid(TAU);
    if w > PI { w - TAU } else { w }
}

/// Simulates one robot over the episode and moves its object (scene variables `3·robot..`).
fn simulate_robot(
    rng: &mut SplitMix64,
    robot: usize,
    frames: usize,
    scene: &mut [Vec<f64>],
) -> RobotSignals {
    let mut out = RobotSignals {
        base: Vec::with_capacity(frames),
        body: Vec::with_capacity(frames),
        hands: Vec::with_capacity(frames),
        contact: Vec::with_capacity(frames),
    };
    let mut rest = [0.0; 29];
    for r in &mut rest {
        *r = rng.range(-0.3, 0.3);
    }
    let mut gait_amp = [0.0; 29];
    let mut gait_cos = [0.0; 29];
    let mut gait_sin = [0.0; 29];
    for j in 0..29 {
        gait_amp[j] = if LEGS.contains(&j) {
            rng.range(0.15, 0.45)
        } else if ARMS.contains(&j) {
            rng.range(0.02, 0.1)
        } else {
            rng.range(0.0, 0.04)
        };
        let phase = rng.range(0.0, TAU);
        gait_cos[j] = phase.cos();
        gait_sin[j] = phase.sin();
    }
    let (mut x, mut y) = (rng.range(-2.0, 2.0), rng.range(-2.0, 2.0));
    let mut yaw = rng.range(-PI, PI);
    let mut body = rest;
    let mut hands = [0.0; 14];
    let obj = 3 * robot;
    let mut object = [rng.range(-2.0, 2.0), rng.range(-2.0, 2.0), TABLE_Z];
    let mut carried = false;
    let mut lift = 0.0;
    // Gait oscillator: a unit phasor rotated each frame (no trig per frame).
    let omega = TAU * rng.range(1.2, 1.9) / 50.0;
    let (rot_c, rot_s) = (omega.cos(), omega.sin());
    let (mut osc_c, mut osc_s) = (1.0, 0.0);

    let mut phases = cycle(rng, true);
    let mut index = 0;
    let mut phase_start = 0;
    let mut arm_from = [0.0; 14];
    let mut arm_to = [0.0; 14];
    let mut hand_from = [0.0; 14];
    for (t, scene_row) in scene.iter_mut().enumerate() {
        if index == phases.len() {
            phases = cycle(rng, false);
            index = 0;
        }
        let (phase, len) = phases[index];
        let f = t - phase_start;
        if f == 0 {
            arm_from.copy_from_slice(&body[ARMS]);
            hand_from = hands;
            for (j, a) in arm_to.iter_mut().enumerate() {
                *a = match phase {
                    Phase::Reach => rest[ARMS.start + j] + rng.range(-0.9, 0.9),
                    Phase::Retract => rest[ARMS.start + j],
                    _ => arm_from[j],
                };
            }
        }
        let p = (f + 1) as f64 / len as f64;
        let mut contact_p: f64 = if carried { 0.99 } else { 0.0 };
        match phase {
            Phase::Wait => {}
            Phase::Walk { speed, turn } | Phase::Carry { speed, turn } => {
                let ramp = ((f + 1) as f64 / 15.0)
                    .min((len - f) as f64 / 15.0)
                    .min(1.0);
                let v = speed * ramp / 50.0;
                x += v * yaw.cos();
                y += v * yaw.sin();
                yaw += turn * ramp / 50.0;
                let (c, s) = (osc_c * rot_c - osc_s * rot_s, osc_c * rot_s + osc_s * rot_c);
                let norm = (c * c + s * s).sqrt();
                osc_c = c / norm;
                osc_s = s / norm;
                for j in 0..29 {
                    if !(carried && ARMS.contains(&j)) {
                        body[j] = rest[j]
                            + ramp * gait_amp[j] * (osc_c * gait_cos[j] + osc_s * gait_sin[j]);
                    }
                }
            }
            Phase::Reach | Phase::Retract => {
                let k = smoothstep(p);
                for j in 0..14 {
                    body[ARMS.start + j] = arm_from[j] + (arm_to[j] - arm_from[j]) * k;
                }
            }
            Phase::Grasp => {
                let k = smoothstep(p / 0.7);
                for (h, from) in hands.iter_mut().zip(hand_from) {
                    *h = from + (HAND_CLOSED - from) * k;
                }
                // Contact once the hand is mostly closed, flickering near the threshold.
                let closure = k;
                contact_p = if closure > 0.8 {
                    0.99
                } else if closure > 0.6 {
                    0.5
                } else {
                    0.0
                };
                if closure > 0.7 && !carried {
                    carried = true;
                }
            }
            Phase::Hold => {}
            Phase::Release => {
                let k = smoothstep((p - 0.3) / 0.7);
                for (h, from) in hands.iter_mut().zip(hand_from) {
                    *h = from * (1.0 - k);
                }
                lift = (1.0 - p / 0.3).clamp(0.0, 1.0) * 0.05;
                contact_p = if k < 0.2 {
                    0.99
                } else if k < 0.4 {
                    0.5
                } else {
                    0.0
                };
                if k >= 0.3 {
                    carried = false;
                }
            }
        }
        if carried {
            if phase == Phase::Grasp {
                lift = (lift + 0.002).min(0.05);
            }
            object[0] = x + 0.45 * yaw.cos();
            object[1] = y + 0.45 * yaw.sin();
            object[2] = TABLE_Z + lift;
        } else if phase == Phase::Release {
            object[2] = TABLE_Z + lift;
        }
        scene_row[obj..obj + 3].copy_from_slice(&object);

        let jitter = if matches!(phase, Phase::Wait | Phase::Hold) {
            3e-4
        } else {
            1e-4
        };
        let mut noisy_body = body;
        for b in &mut noisy_body {
            *b += rng.range(-jitter, jitter);
        }
        let mut noisy_hands = hands;
        for h in &mut noisy_hands {
            *h += rng.range(-jitter, jitter);
        }
        let z = 0.78 + 0.01 * osc_c + rng.range(-1e-4, 1e-4);
        out.base.push([
            x + rng.range(-1e-4, 1e-4),
            y + rng.range(-1e-4, 1e-4),
            z,
            wrap_angle(yaw + rng.range(-2e-4, 2e-4)),
        ]);
        out.body.push(noisy_body);
        out.hands.push(noisy_hands);
        // A stray one-frame touch now and then while reaching.
        let stray = phase == Phase::Reach && rng.chance(0.01);
        out.contact.push(stray || rng.chance(contact_p));

        if f + 1 == len {
            index += 1;
            phase_start = t + 1;
        }
    }
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn episodes_are_deterministic_and_valid() {
        let a = episode(7, 3, 600);
        let b = episode(7, 3, 600);
        assert_eq!(a, b);
        assert_ne!(a, episode(7, 4, 600));
        a.validate().unwrap();
        assert_eq!(a.frames(), episode_frames(7, 3, 600));
        assert_eq!(a.robots.len(), ROBOTS);
        assert_eq!(a.scene_width(), SCENE_VARIABLES);
        // The yaw is raw, in (-pi, pi].
        assert!(a.robots[0].base.iter().all(|r| r[3] > -PI && r[3] <= PI));
    }

    #[test]
    fn episodes_contain_contacts_and_moving_objects() {
        let eps = dataset(11, 10, 1500);
        let contact_frames: usize = eps
            .iter()
            .flat_map(|e| &e.robots)
            .map(|r| r.contact.iter().filter(|&&c| c).count())
            .sum();
        let frames: usize = eps.iter().map(|e| e.frames()).sum();
        assert!(contact_frames > frames / 10, "{contact_frames} of {frames}");
        let moving = eps
            .iter()
            .flat_map(|e| e.scene.windows(2))
            .filter(|w| w[0] != w[1])
            .count();
        assert!(
            moving > frames / 10 && moving < frames,
            "{moving} of {frames}"
        );
        let mean = frames as f64 / 10.0;
        assert!((900.0..2100.0).contains(&mean), "{mean}");
    }
}
