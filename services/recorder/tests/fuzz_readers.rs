//! Episode files are hostile input: `mate verify`, `mate recover` and `mate inspect` must neither
//! panic nor allocate without bound on any bytes. Property tests feed them random bytes, valid
//! episode files with random damage (overwritten bytes, extreme integers, cuts, insertions) and
//! well-formed files whose messages claim absurd sizes.
//!
//! `PROPTEST_CASES` sets the cases per target (default 2,000). The targets run as ordinary tests
//! (panics) and once more in a child process under a 1 GiB address-space cap (`ulimit -v`), where
//! any unbounded allocation aborts the child and fails
//! `fuzz_targets_run_under_a_1_gib_address_space_cap`. A big run:
//! `PROPTEST_CASES=1000000 cargo test -p mate-recorder --test fuzz_readers -- under_a_1_gib`.

use mate_proto::v1;
use mate_recorder::sample::MAX_EPISODE_TICKS;
use mcap::records::{MessageHeader, Metadata};
use proptest::prelude::*;
use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2_000)
}

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: cases(),
        // Shrinking a failure is worth its time; saving it next to the sources is not wanted in
        // CI's read-only checkouts: the failing input is in the test's output.
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// What a file claims, for the well-formed-but-hostile files.
#[derive(Debug, Clone)]
struct Claims {
    planned_ticks: u64,
    last_tick: u64,
    message_tick: u64,
    ticks_expected: String,
    robots_json: String,
    width: u32,
    height: u32,
}

impl Default for Claims {
    fn default() -> Self {
        Self {
            planned_ticks: 4,
            last_tick: 4,
            message_tick: 3,
            ticks_expected: "5".into(),
            robots_json: r#"[{"robot":0}]"#.into(),
            width: 2,
            height: 1,
        }
    }
}

/// A small one-robot episode file: start event, five ticks (tick, world, robot state, command,
/// camera frame), end event, manifest and an attachment.
fn episode_file(compression: Option<mcap::Compression>, claims: &Claims) -> Vec<u8> {
    let mut w = mcap::WriteOptions::new()
        .compression(compression)
        .chunk_size(Some(512))
        .compression_threads(0)
        .profile("mate")
        .create(Cursor::new(Vec::new()))
        .expect("writer");
    let mut channels = BTreeMap::new();
    for (topic, schema) in [
        ("/world/events", "mate.v1.Event"),
        ("/clock/tick", "mate.v1.Tick"),
        ("/world/state", "mate.v1.WorldState"),
        ("/robot/0/state", "mate.v1.RobotState"),
        ("/robot/0/cmd", "mate.v1.Command"),
        ("/robot/0/camera/head", "mate.v1.CameraFrame"),
    ] {
        let schema_id = w.add_schema(schema, "protobuf", b"").expect("schema");
        let id = w
            .add_channel(schema_id, topic, "protobuf", &BTreeMap::new())
            .expect("channel");
        channels.insert(topic, id);
    }
    let mut sequence = 0;
    let mut put = |w: &mut mcap::Writer<Cursor<Vec<u8>>>, topic: &str, tick: u64, data: Vec<u8>| {
        sequence += 1;
        let header = MessageHeader {
            channel_id: channels[topic],
            sequence,
            log_time: tick.saturating_mul(mate_proto::DEFAULT_PERIOD_NANOS),
            publish_time: 0,
        };
        w.write_to_known_channel(&header, &data).expect("message");
    };
    let started = v1::Event {
        kind: Some(v1::event::Kind::EpisodeStarted(v1::EpisodeStarted {
            episode_id: "ep".into(),
            planned_ticks: claims.planned_ticks,
            robots: vec![v1::RobotAssignment::default()],
            ..Default::default()
        })),
        episode_id: "ep".into(),
        ..Default::default()
    };
    put(&mut w, "/world/events", 0, mate_codec::encode(&started));
    for t in 0..5u64 {
        let t = if t == 3 { claims.message_tick } else { t };
        let tick = v1::Tick {
            seq: t,
            episode_id: "ep".into(),
            ..Default::default()
        };
        put(&mut w, "/clock/tick", t, mate_codec::encode(&tick));
        let world = v1::WorldState {
            tick: t,
            stage: t as u32,
            ..Default::default()
        };
        put(&mut w, "/world/state", t, mate_codec::encode(&world));
        let state = v1::RobotState {
            tick: t,
            ..Default::default()
        };
        put(&mut w, "/robot/0/state", t, mate_codec::encode(&state));
        let cmd = v1::Command {
            target_tick: t.saturating_add(1),
            ..Default::default()
        };
        put(&mut w, "/robot/0/cmd", t, mate_codec::encode(&cmd));
        let frame = v1::CameraFrame {
            tick: t,
            camera: "head".into(),
            format: "mono8".into(),
            width: claims.width,
            height: claims.height,
            data: vec![7; 2],
            ..Default::default()
        };
        put(
            &mut w,
            "/robot/0/camera/head",
            t,
            mate_codec::encode(&frame),
        );
    }
    let ended = v1::Event {
        kind: Some(v1::event::Kind::EpisodeEnded(v1::EpisodeEnded {
            episode_id: "ep".into(),
            last_tick: claims.last_tick,
            ..Default::default()
        })),
        episode_id: "ep".into(),
        ..Default::default()
    };
    put(&mut w, "/world/events", 4, mate_codec::encode(&ended));
    w.write_metadata(&Metadata {
        name: "mate.episode".into(),
        metadata: BTreeMap::from([
            ("complete".to_owned(), "true".to_owned()),
            ("ticks_expected".to_owned(), claims.ticks_expected.clone()),
            ("robots".to_owned(), claims.robots_json.clone()),
        ]),
    })
    .expect("metadata");
    w.attach(&mcap::Attachment {
        log_time: 0,
        create_time: 0,
        name: "sim-scenes/open-floor.toml".into(),
        media_type: "application/toml".into(),
        data: std::borrow::Cow::Borrowed(b"duration_secs = 1\n"),
    })
    .expect("attachment");
    w.finish().expect("finish");
    w.into_inner().into_inner()
}

/// Every reader over `bytes`; none may panic. Returns the verdict when the file was readable.
fn read_all(bytes: &[u8]) -> Option<mate_recorder::verify::Verification> {
    let path = Path::new("fuzz.mcap");
    let _ = mate_recorder::inspect::inspect_bytes(path, bytes);
    let verdict = mate_recorder::verify::verify_bytes(&[(path, bytes)]).ok();
    if let Some(v) = &verdict {
        assert!(v.ticks_expected <= MAX_EPISODE_TICKS + 1, "{v:?}");
        assert!(v.missing_ticks.len() <= mate_recorder::verify::MAX_LISTED_MISSING);
        assert!(v.ticks_covered <= v.ticks_expected);
    }
    if let Ok(out) = mate_recorder::verify::recover_into(
        path,
        bytes,
        Path::new("recovered.mcap"),
        Cursor::new(Vec::new()),
    ) {
        let recovered = out.into_inner();
        let again =
            mate_recorder::verify::verify_bytes(&[(Path::new("recovered.mcap"), &recovered)])
                .expect("a recovered file is readable");
        assert!(again.files[0].finalized, "a recovered file is finalized");
        let _ = mate_recorder::inspect::inspect_bytes(Path::new("recovered.mcap"), &recovered);
    }
    verdict
}

/// One way to damage a file.
#[derive(Debug, Clone)]
enum Damage {
    /// Overwrite the byte at (position mod length).
    Byte(usize, u8),
    /// Overwrite 8 bytes with an extreme little-endian integer (a length or an offset).
    Integer(usize, u64),
    /// Cut the file at (position mod length).
    Cut(usize),
    /// Insert bytes at (position mod length).
    Insert(usize, Vec<u8>),
}

fn damage() -> impl Strategy<Value = Damage> {
    let extreme = prop_oneof![
        Just(0u64),
        Just(u64::MAX),
        Just(u64::MAX / 2),
        Just(u32::MAX as u64),
        Just(1 << 40),
        any::<u64>(),
    ];
    prop_oneof![
        4 => (any::<usize>(), any::<u8>()).prop_map(|(p, b)| Damage::Byte(p, b)),
        3 => (any::<usize>(), extreme).prop_map(|(p, v)| Damage::Integer(p, v)),
        1 => any::<usize>().prop_map(Damage::Cut),
        1 => (any::<usize>(), proptest::collection::vec(any::<u8>(), 1..16))
            .prop_map(|(p, b)| Damage::Insert(p, b)),
    ]
}

fn apply(mut bytes: Vec<u8>, damages: &[Damage]) -> Vec<u8> {
    for d in damages {
        if bytes.is_empty() {
            break;
        }
        let n = bytes.len();
        match d {
            Damage::Byte(p, b) => bytes[p % n] = *b,
            Damage::Integer(p, v) => {
                let at = p % n;
                for (i, b) in v.to_le_bytes().iter().enumerate() {
                    if let Some(slot) = bytes.get_mut(at + i) {
                        *slot = *b;
                    }
                }
            }
            Damage::Cut(p) => bytes.truncate(p % n),
            Damage::Insert(p, extra) => {
                let at = p % n;
                bytes.splice(at..at, extra.iter().copied());
            }
        }
    }
    bytes
}

#[test]
fn the_seed_files_are_valid_episodes() {
    for compression in [None, Some(mcap::Compression::Zstd)] {
        let bytes = episode_file(compression, &Claims::default());
        let verdict = read_all(&bytes).expect("readable");
        assert!(verdict.ok, "{verdict}");
        assert_eq!(verdict.ticks_covered, 5, "{verdict}");
    }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn fuzz_random_bytes(
        magic in any::<bool>(),
        tail in proptest::collection::vec(any::<u8>(), 0..2048),
    ) {
        let mut bytes = if magic { mcap::MAGIC.to_vec() } else { Vec::new() };
        bytes.extend(tail);
        read_all(&bytes);
    }

    #[test]
    fn fuzz_damaged_episode_files(
        zstd in any::<bool>(),
        damages in proptest::collection::vec(damage(), 1..6),
    ) {
        static SEEDS: std::sync::OnceLock<[Vec<u8>; 2]> = std::sync::OnceLock::new();
        let seeds = SEEDS.get_or_init(|| {
            [
                episode_file(None, &Claims::default()),
                episode_file(Some(mcap::Compression::Zstd), &Claims::default()),
            ]
        });
        let bytes = apply(seeds[usize::from(zstd)].clone(), &damages);
        read_all(&bytes);
    }

    #[test]
    fn fuzz_files_claiming_absurd_sizes(
        zstd in any::<bool>(),
        planned_ticks in prop_oneof![Just(u64::MAX), Just(1_000_000_000_000), any::<u64>()],
        last_tick in prop_oneof![Just(u64::MAX), Just(4), any::<u64>()],
        message_tick in prop_oneof![Just(u64::MAX), Just(MAX_EPISODE_TICKS + 1), any::<u64>()],
        ticks_expected in prop_oneof![
            Just(u64::MAX.to_string()),
            Just("-1".to_owned()),
            any::<u64>().prop_map(|v| v.to_string()),
            ".*",
        ],
        robots_json in prop_oneof![Just("[".repeat(10_000)), Just("[{}]".to_owned()), ".*"],
        width in any::<u32>(),
        height in any::<u32>(),
    ) {
        let claims = Claims {
            planned_ticks,
            last_tick,
            message_tick,
            ticks_expected,
            robots_json,
            width,
            height,
        };
        let bytes = episode_file(zstd.then_some(mcap::Compression::Zstd), &claims);
        read_all(&bytes).expect("a well-formed file is readable");
    }
}

/// Runs the fuzz targets again in a child process whose address space is capped at 1 GiB: an
/// allocation sized by a claim (10^12 bytes, `u64::MAX` entries) fails there and aborts the
/// child, where the uncapped run might only be slow.
#[cfg(target_os = "linux")]
#[test]
fn fuzz_targets_run_under_a_1_gib_address_space_cap() {
    if std::env::var_os("MATE_FUZZ_CAPPED").is_some() {
        // This is the child: the targets themselves run in it.
        return;
    }
    let exe = std::env::current_exe().expect("test binary");
    let started = std::time::Instant::now();
    let output = std::process::Command::new("sh")
        .arg("-c")
        .arg(r#"ulimit -v 1048576 && exec "$0" fuzz_ --skip fuzz_targets_run --test-threads 1"#)
        .arg(exe)
        .env("MATE_FUZZ_CAPPED", "1")
        .output()
        .expect("sh");
    let text = String::from_utf8_lossy(&output.stdout).into_owned()
        + &String::from_utf8_lossy(&output.stderr);
    assert!(
        output.status.success(),
        "capped run failed ({:?}):\n{text}",
        output.status
    );
    assert!(text.contains("test result: ok. 3 passed"), "{text}");
    eprintln!(
        "capped fuzz run: 3 targets x {} cases in {:.1} s",
        cases(),
        started.elapsed().as_secs_f64()
    );
}
