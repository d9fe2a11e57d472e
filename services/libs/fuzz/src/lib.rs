//! Fuzz targets of the mesh: every decoder and validator that faces the network or a file, fed
//! generated hostile input, on stable Rust.
//!
//! Each [`Target`] pairs a proptest strategy ([`strategies`]) with a check ([`targets`]) that runs
//! the real code path: a command is decoded and offered to the authority's
//! [`mate_authority::inbox::Inbox`] and, when accepted, applied to a real [`mate_world`] world
//! that is stepped, whose state must stay finite; claims and leaves go through
//! [`mate_authority::claims::Claims`] with the one-robot-one-device and token invariants
//! checked after every operation; episode starts through
//! [`mate_authority::names::check_start`]; render leases through
//! `mate_renderer::offline::Lease::try_from`; scene text (arbitrary, and mutated real files of
//! `sim-scenes/`) through `mate_scene::Scene::from_toml_str`.
//!
//! The same strategies and checks serve two runners: this crate's tests run them under
//! proptest's runner (a failure shrinks to a minimal input; `PROPTEST_CASES` sets the cases), and
//! [`run`] (`mate fuzz`) draws inputs from them for a long counted run that does not stop at the
//! first failure: it reports per target the inputs, panics, non-finite world values, invariant
//! violations and the time taken. The crate calls into services, so it sits beside the `mate`
//! binary in the dependency order, not below the services (docs/decisions/0029).

pub mod strategies;
pub mod targets;

use proptest::strategy::{Strategy, ValueTree};
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use std::time::{Duration, Instant};

/// What one check made of one input.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Outcome {
    /// The input was accepted (it reached the world, the claims, the renderer, the scene).
    pub accepted: bool,
    /// Non-finite values found in what the accepted input produced (world state).
    pub non_finite: u64,
    /// Invariants the code under test broke for this input.
    pub violations: u64,
}

impl Outcome {
    /// Refused, nothing else to say.
    pub const REFUSED: Outcome = Outcome {
        accepted: false,
        non_finite: 0,
        violations: 0,
    };

    /// Whether nothing went wrong.
    pub fn clean(&self) -> bool {
        self.non_finite == 0 && self.violations == 0
    }
}

/// The figures of one target's run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Figures {
    /// The target's name.
    pub target: &'static str,
    /// Inputs checked.
    pub inputs: u64,
    /// Inputs the code under test accepted.
    pub accepted: u64,
    /// Inputs whose check panicked.
    pub panics: u64,
    /// Non-finite values that reached the world.
    pub non_finite: u64,
    /// Invariant violations.
    pub violations: u64,
    /// Wall time of the run.
    pub elapsed: Duration,
    /// The first failing input (Debug, cut to 2,000 characters), if any.
    pub first_failure: Option<String>,
}

impl Figures {
    /// Whether the run found nothing.
    pub fn clean(&self) -> bool {
        self.panics == 0 && self.non_finite == 0 && self.violations == 0
    }
}

/// One fuzz target.
pub struct Target {
    /// Its name (`mate fuzz --target NAME`).
    pub name: &'static str,
    /// What it feeds where.
    pub about: &'static str,
    run: fn(u64, u64, &dyn Fn(u64)) -> Figures,
}

impl Target {
    /// Runs `cases` inputs drawn with `seed`.
    pub fn run(&self, cases: u64, seed: u64) -> Figures {
        (self.run)(cases, seed, &|_| {})
    }

    /// [`Target::run`], calling `on_input(inputs_done)` after each input (`mate fuzz`'s
    /// progress bar).
    pub fn run_with_progress(&self, cases: u64, seed: u64, on_input: &dyn Fn(u64)) -> Figures {
        (self.run)(cases, seed, on_input)
    }
}

/// Every target, in the order `mate fuzz` runs them.
pub fn all() -> Vec<Target> {
    vec![
        Target {
            name: "command",
            about: "Command bytes → codec → authority inbox → the articulated world of open-floor (finite state)",
            run: |cases, seed, on_input| {
                let mut bench = targets::CommandBench::new("open-floor");
                draw_with_progress(
                    "command",
                    strategies::command_input(),
                    cases,
                    seed,
                    on_input,
                    |i| bench.check(i),
                )
            },
        },
        Target {
            name: "command-g1",
            about: "as `command`, into the articulated G1 world of bottle-handoff",
            run: |cases, seed, on_input| {
                let mut bench = targets::CommandBench::new("bottle-handoff");
                draw_with_progress(
                    "command-g1",
                    strategies::command_input(),
                    cases,
                    seed,
                    on_input,
                    |i| bench.check(i),
                )
            },
        },
        Target {
            name: "claims",
            about: "claim / leave / lease sequences (wire and built) → Claims, invariants after each",
            run: |cases, seed, on_input| {
                draw_with_progress(
                    "claims",
                    strategies::claim_script(),
                    cases,
                    seed,
                    on_input,
                    |script| targets::check_claims(script),
                )
            },
        },
        Target {
            name: "episode",
            about: "EpisodeControl bytes and EpisodeStart (names, huge ticks) → check_start",
            run: |cases, seed, on_input| {
                draw_with_progress(
                    "episode",
                    strategies::episode_input(),
                    cases,
                    seed,
                    on_input,
                    targets::check_episode,
                )
            },
        },
        Target {
            name: "lease",
            about: "RenderLease bytes and built leases → offline::Lease::try_from",
            run: |cases, seed, on_input| {
                draw_with_progress(
                    "lease",
                    strategies::lease_input(),
                    cases,
                    seed,
                    on_input,
                    targets::check_lease,
                )
            },
        },
        Target {
            name: "scene",
            about: "arbitrary text and mutated sim-scenes/ files → Scene::from_toml_str, describe",
            run: |cases, seed, on_input| {
                let corpus = targets::SceneCorpus::load();
                draw_with_progress(
                    "scene",
                    strategies::scene_input(corpus.len()),
                    cases,
                    seed,
                    on_input,
                    |i| corpus.check(i),
                )
            },
        },
    ]
}

/// Draws `cases` inputs from `strategy` (seeded by `seed`) and checks each, catching panics.
pub fn draw<S: Strategy>(
    target: &'static str,
    strategy: S,
    cases: u64,
    seed: u64,
    check: impl FnMut(&S::Value) -> Outcome,
) -> Figures {
    draw_with_progress(target, strategy, cases, seed, &|_| {}, check)
}

/// [`draw`], calling `on_input(inputs_done)` after each input.
pub fn draw_with_progress<S: Strategy>(
    target: &'static str,
    strategy: S,
    cases: u64,
    seed: u64,
    on_input: &dyn Fn(u64),
    mut check: impl FnMut(&S::Value) -> Outcome,
) -> Figures {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&(target.len() as u64).to_le_bytes());
    let rng = TestRng::from_seed(RngAlgorithm::ChaCha, &key);
    let mut runner = TestRunner::new_with_rng(Config::default(), rng);
    let mut figures = Figures {
        target,
        ..Figures::default()
    };
    let started = Instant::now();
    for _ in 0..cases {
        let Ok(tree) = strategy.new_tree(&mut runner) else {
            continue;
        };
        let input = tree.current();
        figures.inputs += 1;
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| check(&input)));
        let failed = match outcome {
            Ok(o) => {
                figures.accepted += u64::from(o.accepted);
                figures.non_finite += o.non_finite;
                figures.violations += o.violations;
                !o.clean()
            }
            Err(_) => {
                figures.panics += 1;
                true
            }
        };
        if failed && figures.first_failure.is_none() {
            let shown: String = format!("{input:?}").chars().take(2_000).collect();
            figures.first_failure = Some(shown);
        }
        on_input(figures.inputs);
    }
    figures.elapsed = started.elapsed();
    figures
}
