//! The generators: proptest strategies of hostile input, one family per target. Each mixes raw
//! bytes (the decoder's own surface), well-formed messages with hostile values (NaN, infinities,
//! extreme integers, wrong lengths, wrong tokens, path-like names) and, for files, real files
//! with random damage.

use mate_proto::domain::MAX_EPISODE_TICKS;
use mate_proto::v1;
use mate_proto::{BODY_JOINTS, HAND_JOINTS};
use proptest::collection::vec;
use proptest::prelude::*;

/// Floats a hostile sender puts in a message: mostly in range, some extreme but finite, some not
/// numbers at all.
pub fn hostile_f64() -> BoxedStrategy<f64> {
    prop_oneof![
        6 => -4.0f64..4.0,
        2 => extreme_finite_f64(),
        1 => prop_oneof![
            Just(f64::NAN),
            Just(-f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
        ],
        1 => any::<f64>(),
    ]
    .boxed()
}

/// Finite floats far outside any limit (the world must clamp them).
pub fn extreme_finite_f64() -> BoxedStrategy<f64> {
    prop_oneof![
        Just(f64::MAX),
        Just(f64::MIN),
        Just(f64::MIN_POSITIVE),
        Just(-0.0),
        Just(1e300),
        Just(-1e300),
        Just(1e-310),
        -1e12f64..1e12,
    ]
    .boxed()
}

/// Integers at the edges of their type and a few ordinary ones.
pub fn edgy_u64() -> BoxedStrategy<u64> {
    prop_oneof![
        3 => 0u64..300,
        1 => Just(u64::MAX),
        1 => Just(u64::MAX - 1),
        1 => Just(1u64 << 63),
        1 => Just(MAX_EPISODE_TICKS),
        1 => Just(MAX_EPISODE_TICKS + 1),
        2 => any::<u64>(),
    ]
    .boxed()
}

/// `n` floats, or (rarely) a wrong number of them; all clean, finite with extremes, or hostile.
fn floats(n: usize) -> BoxedStrategy<Vec<f64>> {
    let len = prop_oneof![12 => Just(n), 1 => 0..n + 8];
    let mode = 0u8..3;
    (
        vec(-4.0f64..4.0, n + 8),
        vec(hostile_f64(), n + 8),
        len,
        mode,
    )
        .prop_map(|(clean, hostile, len, mode)| {
            let mut v = if mode == 2 { hostile } else { clean };
            if mode == 1 {
                // Finite, but now and then far outside every limit.
                for (i, x) in v.iter_mut().enumerate() {
                    if i % 7 == 3 {
                        *x *= 1e9;
                    }
                }
            }
            v.truncate(len);
            v
        })
        .boxed()
}

/// A whole-body command with hostile values.
pub fn body() -> BoxedStrategy<v1::WholeBodyCommand> {
    (
        vec(hostile_f64(), 6),
        floats(BODY_JOINTS),
        prop_oneof![3 => Just(Vec::new()), 1 => floats(BODY_JOINTS)],
        floats(HAND_JOINTS),
        any::<bool>(),
    )
        .prop_map(|(base, body, velocity, hands, clean_base)| {
            let b = |i: usize| {
                if clean_base {
                    base[i].clamp(-1.0, 1.0)
                } else {
                    base[i]
                }
            };
            v1::WholeBodyCommand {
                base_vx_mps: b(0),
                base_vy_mps: b(1),
                base_yaw_rate_radps: b(2),
                base_height_m: if clean_base { 0.75 } else { base[3] },
                torso_roll_rad: b(4),
                torso_pitch_rad: b(5),
                body_joint_target_rad: body,
                body_joint_velocity_radps: velocity,
                hand_joint_target_rad: hands,
            }
        })
        .boxed()
}

/// Which token a command or a leave shows.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TokenPick {
    /// The claim's token, whole.
    Right,
    /// No token.
    Empty,
    /// The claim's token with one bit flipped (byte, bit).
    Flipped(u8, u8),
    /// The first 8 bytes only.
    Half,
    /// The deprecated u64 field set to the token's first 8 bytes, no `claim_token_v2`.
    Legacy,
    /// Arbitrary bytes.
    Bytes(Vec<u8>),
}

fn token_pick() -> BoxedStrategy<TokenPick> {
    prop_oneof![
        8 => Just(TokenPick::Right),
        1 => Just(TokenPick::Empty),
        1 => (0u8..16, 0u8..8).prop_map(|(b, i)| TokenPick::Flipped(b, i)),
        1 => Just(TokenPick::Half),
        1 => Just(TokenPick::Legacy),
        1 => vec(any::<u8>(), 0..40).prop_map(TokenPick::Bytes),
    ]
    .boxed()
}

/// A command built field by field, before its token is filled in.
#[derive(Debug, Clone)]
pub struct CommandCase {
    /// The command (token fields empty).
    pub command: v1::Command,
    /// The token it shows.
    pub token: TokenPick,
    /// The robot of the key it is put on (`None`: not a robot key).
    pub key_robot: Option<u32>,
    /// The tick the authority steps to next.
    pub next_tick: u64,
    /// Unknown-field padding appended to the encoding (field 15, length-delimited).
    pub padding: usize,
}

/// What the command target is fed.
#[derive(Debug, Clone)]
pub enum CommandInput {
    /// Arbitrary bytes on a robot's `cmd` key.
    Bytes(Vec<u8>),
    /// A command with hostile values.
    Built(CommandCase),
    /// The encoding of a built command with bytes overwritten (position, value).
    Damaged(CommandCase, Vec<(usize, u8)>),
}

fn robot_index() -> BoxedStrategy<u32> {
    prop_oneof![8 => Just(0u32), 1 => Just(1u32), 1 => Just(u32::MAX), 1 => any::<u32>()].boxed()
}

/// A command with hostile values and the circumstances of its arrival.
pub fn command_case() -> BoxedStrategy<CommandCase> {
    let device = prop_oneof![
        8 => Just("dev0".to_owned()),
        1 => Just("dev1".to_owned()),
        1 => ".{0,40}",
    ];
    let next_tick = prop_oneof![4 => 0u64..50, 1 => edgy_u64()];
    let lead = prop_oneof![4 => 0u64..3, 1 => 0u64..400, 1 => any::<u64>()];
    (
        (robot_index(), device, edgy_u64(), next_tick, lead),
        (any::<u64>(), any::<i64>(), prop_oneof![6 => Just(true), 1 => Just(false)]),
        prop_oneof![12 => body().prop_map(Some), 1 => Just(None)],
        token_pick(),
        prop_oneof![8 => Just(Some(0u32)), 1 => Just(Some(1u32)), 1 => Just(None), 1 => any::<u32>().prop_map(Some)],
        prop_oneof![8 => Just(0usize), 1 => 1usize..4096],
    )
        .prop_map(
            |((robot, device, seq, next_tick, lead), (sent, offset, enable), body, token, key, padding)| {
                CommandCase {
                    command: v1::Command {
                        robot_index: robot,
                        device_id: device,
                        seq,
                        target_tick: next_tick.saturating_add(lead),
                        sent_wall_nanos: sent,
                        clock_offset_nanos: offset,
                        enable,
                        body,
                        claim_token: 0,
                        claim_token_v2: Vec::new(),
                        imposed_state: None,
                    },
                    token,
                    key_robot: key,
                    next_tick,
                    padding,
                }
            },
        )
        .boxed()
}

/// What the command target is fed: bytes, built commands, damaged encodings.
pub fn command_input() -> BoxedStrategy<CommandInput> {
    prop_oneof![
        1 => vec(any::<u8>(), 0..600).prop_map(CommandInput::Bytes),
        6 => command_case().prop_map(CommandInput::Built),
        1 => (command_case(), vec((any::<usize>(), any::<u8>()), 1..6))
            .prop_map(|(c, d)| CommandInput::Damaged(c, d)),
    ]
    .boxed()
}

/// One operation of a claims script.
#[derive(Debug, Clone)]
pub enum ClaimOp {
    /// A claim by device `device` (of a few) on `robot`, showing a token.
    Claim {
        /// Robot asked for (0..4; the scene has 2).
        robot: u32,
        /// Device (of 3).
        device: u8,
        /// The token shown.
        token: HeldPick,
        /// Whether the session is the authority's.
        session_ok: bool,
    },
    /// A leave.
    Leave {
        /// Robot.
        robot: u32,
        /// Device (of 3).
        device: u8,
        /// The token shown.
        token: HeldPick,
    },
    /// A claim request as bytes off the wire.
    Wire(Vec<u8>),
    /// A sign of robot `robot`'s gateway.
    Renew(u32),
    /// Time passes (s).
    Wait(u8),
}

/// A token a claims script shows.
#[derive(Debug, Clone)]
pub enum HeldPick {
    /// None.
    Empty,
    /// The `n`-th token the script was given (modulo how many; none yet: empty).
    Issued(usize),
    /// The current token of the robot named, whoever holds it (a thief that learned it).
    CurrentOf(u32),
    /// Arbitrary bytes.
    Bytes(Vec<u8>),
}

fn held_pick() -> BoxedStrategy<HeldPick> {
    prop_oneof![
        2 => Just(HeldPick::Empty),
        3 => any::<usize>().prop_map(HeldPick::Issued),
        2 => (0u32..3).prop_map(HeldPick::CurrentOf),
        1 => vec(any::<u8>(), 0..20).prop_map(HeldPick::Bytes),
    ]
    .boxed()
}

/// A script of up to 24 claims-table operations.
pub fn claim_script() -> BoxedStrategy<Vec<ClaimOp>> {
    let op = prop_oneof![
        6 => (0u32..4, 0u8..3, held_pick(), prop_oneof![9 => Just(true), 1 => Just(false)])
            .prop_map(|(robot, device, token, session_ok)| ClaimOp::Claim { robot, device, token, session_ok }),
        2 => (0u32..4, 0u8..3, held_pick()).prop_map(|(robot, device, token)| ClaimOp::Leave { robot, device, token }),
        1 => vec(any::<u8>(), 0..200).prop_map(ClaimOp::Wire),
        1 => (0u32..3).prop_map(ClaimOp::Renew),
        2 => (0u8..16).prop_map(ClaimOp::Wait),
    ];
    vec(op, 1..24).boxed()
}

/// What the episode target is fed.
#[derive(Debug, Clone)]
pub enum EpisodeInput {
    /// `EpisodeControl` bytes off the wire.
    Bytes(Vec<u8>),
    /// A start with hostile names and tick counts.
    Start(v1::EpisodeStart),
}

/// Names a hostile client asks for: good ones, paths, long, odd characters.
pub fn hostile_name() -> BoxedStrategy<String> {
    prop_oneof![
        2 => Just(String::new()),
        2 => "[a-z0-9_.-]{1,70}",
        1 => Just("open-floor".to_owned()),
        1 => Just("../../etc/passwd".to_owned()),
        1 => Just("..".to_owned()),
        1 => Just("a/b".to_owned()),
        1 => Just("C:\\x".to_owned()),
        1 => Just("x".repeat(65)),
        2 => ".{0,80}",
    ]
    .boxed()
}

/// What the episode target is fed: bytes and starts.
pub fn episode_input() -> BoxedStrategy<EpisodeInput> {
    let start = (
        hostile_name(),
        any::<u64>(),
        any::<i32>(),
        edgy_u64(),
        hostile_name(),
        vec(hostile_name(), 0..20),
    )
        .prop_map(
            |(task, seed, mode, ticks, episode_id, tags)| v1::EpisodeStart {
                task,
                seed,
                mode,
                ticks,
                episode_id,
                tags,
            },
        );
    prop_oneof![
        1 => vec(any::<u8>(), 0..300).prop_map(EpisodeInput::Bytes),
        3 => start.prop_map(EpisodeInput::Start),
    ]
    .boxed()
}

/// What the lease target is fed.
#[derive(Debug, Clone)]
pub enum LeaseInput {
    /// `RenderLease` bytes off the wire.
    Bytes(Vec<u8>),
    /// A lease with hostile fields.
    Built(Box<v1::RenderLease>),
}

fn rgb() -> BoxedStrategy<v1::Rgb> {
    (hostile_f64(), hostile_f64(), hostile_f64())
        .prop_map(|(r, g, b)| v1::Rgb {
            r: r as f32,
            g: g as f32,
            b: b as f32,
        })
        .boxed()
}

fn camera() -> BoxedStrategy<v1::RenderCamera> {
    (
        prop_oneof![3 => Just("head".to_owned()), 1 => hostile_name()],
        prop_oneof![3 => Just("head_link".to_owned()), 1 => hostile_name()],
        vec(hostile_f64(), 10),
        prop_oneof![3 => 1u32..2000, 1 => any::<u32>()],
        prop_oneof![3 => 1u32..2000, 1 => any::<u32>()],
    )
        .prop_map(|(name, mount, f, width_px, height_px)| v1::RenderCamera {
            name,
            mount,
            x_m: f[0],
            y_m: f[1],
            z_m: f[2],
            roll_rad: f[3],
            pitch_rad: f[4],
            yaw_rad: f[5],
            width_px,
            height_px,
            horizontal_fov_rad: f[6].abs().min(3.0),
            baseline_m: f[7],
            near_m: f[8],
            far_m: f[9],
        })
        .boxed()
}

/// A lease with hostile fields: names, hashes, cameras, sizes, frames and world ticks.
pub fn lease() -> BoxedStrategy<v1::RenderLease> {
    let hash = prop_oneof![3 => "[0-9a-f]{64}", 1 => ".{0,70}"];
    let frames = vec(
        (
            edgy_u64(),
            prop_oneof![4 => 0u32..2, 1 => any::<u32>()],
            prop_oneof![4 => 0u32..2, 1 => any::<u32>()],
        )
            .prop_map(|(tick, camera_index, robot_index)| v1::RenderFrameJob {
                tick,
                camera_index,
                robot_index,
            }),
        0..40,
    );
    let worlds = vec(
        edgy_u64().prop_map(|tick| v1::WorldState {
            tick,
            ..Default::default()
        }),
        0..20,
    );
    let appearance =
        (vec(rgb(), 0..4), vec(rgb(), 0..3)).prop_map(|(robot_rgb, named)| v1::RenderAppearance {
            sky_rgb: named.first().cloned(),
            robot_rgb,
            colors: named
                .into_iter()
                .enumerate()
                .map(|(i, rgb)| v1::NamedRgb {
                    name: format!("object{i}"),
                    rgb: Some(rgb),
                })
                .collect(),
            ..Default::default()
        });
    (
        (
            hostile_name(),
            edgy_u64(),
            prop_oneof![3 => Just("open-floor".to_owned()), 1 => hostile_name()],
            hash,
        ),
        vec(camera(), 0..20),
        prop_oneof![3 => appearance.prop_map(Some), 1 => Just(None)],
        prop_oneof![3 => 1i32..=100, 1 => any::<i32>()],
        frames,
        worlds,
    )
        .prop_map(
            |(
                (job_id, chunk, scene, scene_sha256),
                cameras,
                appearance,
                jpeg_quality,
                frames,
                worlds,
            )| {
                v1::RenderLease {
                    job_id,
                    chunk,
                    scene,
                    scene_sha256,
                    cameras,
                    appearance,
                    jpeg_quality,
                    frames,
                    worlds,
                }
            },
        )
        .boxed()
}

/// What the lease target is fed: bytes and built leases.
pub fn lease_input() -> BoxedStrategy<LeaseInput> {
    prop_oneof![
        1 => vec(any::<u8>(), 0..600).prop_map(LeaseInput::Bytes),
        3 => lease().prop_map(|l| LeaseInput::Built(Box::new(l))),
    ]
    .boxed()
}

/// One damage done to a scene file's text.
#[derive(Debug, Clone)]
pub enum Damage {
    /// Insert a piece at a position (a fraction of the length, in 1/65536).
    Insert(u16, &'static str),
    /// Replace the number or word at a position by a piece.
    Replace(u16, &'static str),
    /// Delete the line at a position.
    DeleteLine(u16),
    /// Repeat the line at a position `n` times.
    RepeatLine(u16, u16),
    /// Cut the text at a position.
    Cut(u16),
}

/// Pieces damage puts into a scene: numbers no scene should hold, TOML syntax, path names.
pub const PIECES: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "+inf",
    "-1",
    "0",
    "0.0",
    "-0.0",
    "1e308",
    "-1e308",
    "1e-320",
    "99999999999999999999",
    "18446744073709551615",
    "-9223372036854775808",
    "4294967296",
    "\"\"",
    "\"../../etc/passwd\"",
    "[",
    "]",
    "=",
    "\n",
    "\n[[robot]]\n",
    "\n[[object]]\n",
    "\n[scene]\n",
    "{}",
    "[]",
    "[0.0, 0.0]",
    "[nan, nan, nan]",
    "true",
    "\"\u{0}\"",
];

fn damage() -> BoxedStrategy<Damage> {
    let piece = proptest::sample::select(PIECES);
    prop_oneof![
        2 => (any::<u16>(), piece.clone()).prop_map(|(p, s)| Damage::Insert(p, s)),
        4 => (any::<u16>(), piece).prop_map(|(p, s)| Damage::Replace(p, s)),
        1 => any::<u16>().prop_map(Damage::DeleteLine),
        1 => (any::<u16>(), prop_oneof![3 => 2u16..4, 1 => 4u16..2000]).prop_map(|(p, n)| Damage::RepeatLine(p, n)),
        1 => any::<u16>().prop_map(Damage::Cut),
    ]
    .boxed()
}

/// What the scene target is fed.
#[derive(Debug, Clone)]
pub enum SceneInput {
    /// Arbitrary text.
    Text(String),
    /// Real file number `file` (of the corpus) with damage.
    Damaged(usize, Vec<Damage>),
}

/// What the scene target is fed: arbitrary text and damaged real files (`files` of them).
pub fn scene_input(files: usize) -> BoxedStrategy<SceneInput> {
    let files = files.max(1);
    prop_oneof![
        1 => ".{0,400}".prop_map(SceneInput::Text),
        6 => (0..files, vec(damage(), 1..5)).prop_map(|(f, d)| SceneInput::Damaged(f, d)),
    ]
    .boxed()
}
