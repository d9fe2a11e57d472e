//! Wide-area operation: robot 0's gateway reaches the authority through an emulated WAN link
//! (80 ms round trip, ±8 ms jitter, 1 % packet loss), robot 1's over loopback. Checked on the
//! recording: robot 0's commands are applied in order, their ages are recorded, no command is
//! held past the watchdog's stale limit (the robot is put in safe hold instead), and robot 1 is
//! never held. The apply rate and the age percentiles are printed.
//!
//! How the link is emulated, honestly: this machine's kernel has no `netem` qdisc, so the delay
//! and the jitter come from a userspace TCP relay in this test (every chunk is forwarded 40 ms
//! ± 8 ms after it arrived, in order, each direction), and the loss from an nftables rule that
//! drops 1 % of the packets to and from the relay's port at random: real segments are lost and
//! the kernel's TCP recovers them (fast retransmit or RTO), as on a lossy WAN. Without root or
//! nftables the loss is left out, and the test says so on stderr.

mod common;

use common::{MATE, Procs, endpoint, mcap_files, spawn, temp_dir};
use mate_proto::v1;
use std::process::{Command, Stdio};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::time::Instant;

const ONE_WAY: Duration = Duration::from_millis(40);
const JITTER_MS: u64 = 8;
const STALE_LIMIT_TICKS: u64 = 12;

/// Forwards `from` to `to`, each chunk delayed by ONE_WAY ± jitter, never reordered.
async fn delayed_pump(
    mut from: tokio::net::tcp::OwnedReadHalf,
    mut to: tokio::net::tcp::OwnedWriteHalf,
    seed: u64,
) {
    let (tx, mut rx) = tokio::sync::mpsc::channel::<(Instant, Vec<u8>)>(8192);
    let writer = tokio::spawn(async move {
        while let Some((at, bytes)) = rx.recv().await {
            tokio::time::sleep_until(at).await;
            if to.write_all(&bytes).await.is_err() {
                break;
            }
        }
    });
    let mut rng = seed | 1;
    let mut last = Instant::now();
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        let n = match from.read(&mut buf).await {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        // xorshift64: jitter uniform in [−JITTER_MS, +JITTER_MS].
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        let jitter_ms = (rng % (2 * JITTER_MS + 1)) as i64 - JITTER_MS as i64;
        let delay = ONE_WAY.as_millis() as i64 + jitter_ms;
        let at = (Instant::now() + Duration::from_millis(delay as u64)).max(last);
        last = at;
        if tx.send((at, buf[..n].to_vec())).await.is_err() {
            break;
        }
    }
    drop(tx);
    let _ = writer.await;
}

/// The relay: 127.0.0.1:`port` → `upstream`.
async fn relay(listener: TcpListener, upstream: String) {
    let mut seed = 0x9E37_79B9_7F4A_7C15u64;
    while let Ok((client, _)) = listener.accept().await {
        let Ok(server) = TcpStream::connect(&upstream).await else {
            continue;
        };
        let _ = client.set_nodelay(true);
        let _ = server.set_nodelay(true);
        let (cr, cw) = client.into_split();
        let (sr, sw) = server.into_split();
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
        tokio::spawn(delayed_pump(cr, sw, seed));
        tokio::spawn(delayed_pump(sr, cw, seed ^ 0xABCD));
    }
}

/// An nftables table dropping 1 % of the packets to and from `port`; removed when dropped.
struct Loss(Option<String>);

impl Loss {
    fn install(port: u16) -> Self {
        let table = format!("mate_wan_{}", std::process::id());
        let script = format!(
            "table inet {table} {{\n chain out {{\n  type filter hook output priority 0; policy accept;\n  tcp dport {port} numgen random mod 100 < 1 counter drop\n  tcp sport {port} numgen random mod 100 < 1 counter drop\n }}\n}}\n"
        );
        let applied = Command::new("nft")
            .args(["-f", "-"])
            .stdin(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .and_then(|mut child| {
                use std::io::Write;
                child
                    .stdin
                    .take()
                    .expect("stdin")
                    .write_all(script.as_bytes())?;
                child.wait_with_output()
            });
        match applied {
            Ok(out) if out.status.success() => Self(Some(table)),
            Ok(out) => {
                eprintln!(
                    "WAN test: 1 % loss NOT applied (nft refused: {}); delay and jitter only",
                    String::from_utf8_lossy(&out.stderr).trim()
                );
                Self(None)
            }
            Err(err) => {
                eprintln!("WAN test: 1 % loss NOT applied (no nft: {err}); delay and jitter only");
                Self(None)
            }
        }
    }
}

impl Loss {
    /// Packets the rules dropped so far.
    fn dropped(&self) -> Option<u64> {
        let table = self.0.as_ref()?;
        let out = Command::new("nft")
            .args(["list", "table", "inet", table])
            .output()
            .ok()?;
        let text = String::from_utf8_lossy(&out.stdout);
        let words: Vec<&str> = text.split_whitespace().collect();
        Some(
            words
                .windows(2)
                .filter(|w| w[0] == "packets")
                .filter_map(|w| w[1].parse::<u64>().ok())
                .sum(),
        )
    }
}

impl Drop for Loss {
    fn drop(&mut self) {
        if let Some(table) = &self.0 {
            let _ = Command::new("nft")
                .args(["delete", "table", "inet", table])
                .status();
        }
    }
}

fn percentile(sorted: &[i64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize] as f64 / 1e6
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn commands_over_a_lossy_80ms_link_apply_in_order_and_never_go_stale() {
    let (ep, out) = (endpoint(), temp_dir("wan"));
    let out_arg = out.to_str().expect("utf-8").to_owned();
    let authority_addr = ep.trim_start_matches("tcp/").to_owned();
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("relay");
    let relay_port = listener.local_addr().expect("addr").port();
    let relay_ep = format!("tcp/127.0.0.1:{relay_port}");
    let mut procs = Procs(Vec::new());
    procs
        .0
        .push(spawn(&["authority", "--session", "wan", "--listen", &ep]));
    tokio::time::sleep(Duration::from_millis(300)).await;
    let relay_task = tokio::spawn(relay(listener, authority_addr));
    let loss = Loss::install(relay_port);
    let lossy = loss.0.is_some();
    let join = ["--session", "wan", "--connect", ep.as_str()];
    procs.0.push(spawn(
        &[&["recorder", "--out", &out_arg][..], &join].concat(),
    ));
    procs
        .0
        .push(spawn(&[&["gateway", "--robot", "1"][..], &join].concat()));
    // Robot 0's gateway is a Zenoh client of the authority through the relay only (a client
    // does not open direct links to the other peers it hears of).
    procs.0.push(spawn(&[
        "gateway",
        "--robot",
        "0",
        "--session",
        "wan",
        "--mode",
        "client",
        "--connect",
        &relay_ep,
    ]));
    let status = tokio::task::spawn_blocking(move || {
        Command::new(MATE)
            .args([
                "episode",
                "--session",
                "wan",
                "--connect",
                &ep,
                "--pace",
                "realtime",
                "--ticks",
                "500",
                "--seed",
                "6",
            ])
            .env("MATE_LOG", "warn")
            .status()
            .expect("episode")
    })
    .await
    .expect("join");
    assert!(status.success());
    drop(procs);
    let dropped = loss.dropped();
    drop(loss);
    relay_task.abort();

    let files = mcap_files(&out);
    let bytes = std::fs::read(&files[0]).expect("read");
    let mut states: [Vec<v1::RobotState>; 2] = [Vec::new(), Vec::new()];
    for m in mcap::MessageStream::new(&bytes).expect("mcap") {
        let m = m.expect("message");
        if m.channel
            .schema
            .as_ref()
            .is_some_and(|s| s.name == "mate.v1.RobotState")
        {
            let s: v1::RobotState = mate_codec::decode_untagged(&m.data).expect("state");
            states[s.robot_index as usize].push(s);
        }
    }
    for r in &mut states {
        r.retain(|s| s.tick > 0);
        r.sort_by_key(|s| s.tick);
    }
    let status_of = |s: &v1::RobotState| {
        v1::CommandStatus::try_from(s.command_status).unwrap_or(v1::CommandStatus::Unspecified)
    };
    let r0 = &states[0];
    assert!(r0.len() >= 490, "robot 0 states recorded: {}", r0.len());
    let count = |st: v1::CommandStatus| r0.iter().filter(|s| status_of(s) == st).count();
    let (fresh, late, held, safe) = (
        count(v1::CommandStatus::Fresh),
        count(v1::CommandStatus::Late),
        count(v1::CommandStatus::Held),
        count(v1::CommandStatus::SafeHold),
    );
    let applied: Vec<&v1::RobotState> = r0
        .iter()
        .filter(|s| {
            matches!(
                status_of(s),
                v1::CommandStatus::Fresh | v1::CommandStatus::Late
            )
        })
        .collect();
    let mut ages: Vec<i64> = applied.iter().map(|s| s.command_age_nanos).collect();
    ages.sort_unstable();
    let ticks = r0.len();
    println!(
        "WAN robot 0 ({}, {} packets dropped): {ticks} ticks, applied {:.1} % (fresh {fresh}, late {late}), held {held}, safe hold {safe}; command age p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
        if lossy {
            "80 ms RTT, ±8 ms jitter, 1 % loss"
        } else {
            "80 ms RTT, ±8 ms jitter, NO loss"
        },
        dropped.map_or("no".to_owned(), |n| n.to_string()),
        100.0 * applied.len() as f64 / ticks as f64,
        percentile(&ages, 0.5),
        percentile(&ages, 0.99),
        percentile(&ages, 1.0),
    );
    // In order: every applied command is newer than the one before it.
    assert!(
        applied
            .windows(2)
            .all(|w| w[1].applied_command_seq > w[0].applied_command_seq),
        "robot 0's commands were applied out of order"
    );
    // Ages are recorded, and they show the link: at least the one-way delay.
    assert!(
        ages.iter().all(|&a| a > 0),
        "an applied command without its age"
    );
    assert!(
        percentile(&ages, 0.5) > 30.0,
        "p50 age {} ms",
        percentile(&ages, 0.5)
    );
    // Never driven by a stale command: a command is held at most the stale limit, after which
    // the robot is in safe hold until a fresh command arrives.
    let mut run = 0u64;
    for s in r0 {
        match status_of(s) {
            v1::CommandStatus::Held => {
                run += 1;
                assert!(
                    run <= STALE_LIMIT_TICKS,
                    "robot 0 held a command {run} ticks at tick {}",
                    s.tick
                );
            }
            _ => run = 0,
        }
    }
    for w in r0.windows(2) {
        if status_of(&w[0]) == v1::CommandStatus::SafeHold
            && status_of(&w[1]) != v1::CommandStatus::SafeHold
        {
            assert_eq!(
                status_of(&w[1]),
                v1::CommandStatus::Fresh,
                "hold left on a stale command"
            );
        }
    }
    // With the realtime lead over the round trip, most commands arrive before their tick.
    assert!(
        applied.len() as f64 >= 0.9 * ticks as f64,
        "only {} of {ticks} ticks applied a command",
        applied.len()
    );
    let r1 = &states[1];
    assert!(
        r1.iter()
            .all(|s| status_of(s) != v1::CommandStatus::SafeHold),
        "the loopback robot must not be held"
    );
    let _ = std::fs::remove_dir_all(out);
}
