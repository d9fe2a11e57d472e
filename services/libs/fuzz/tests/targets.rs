//! Every fuzz target under proptest's runner: a failure shrinks to a minimal input and is
//! printed. `PROPTEST_CASES` sets the cases per target (default 2,000; `command-g1` steps the
//! articulated world and runs a tenth of them). A big run:
//! `PROPTEST_CASES=1000000 cargo test -p mate-fuzz --test targets`, or `mate fuzz --cases N`.

use mate_fuzz::{strategies, targets};
use proptest::prelude::*;
use std::cell::RefCell;

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2_000)
}

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        // The failing input is in the test's output; CI's checkouts are read-only.
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

thread_local! {
    static SERVO: RefCell<targets::CommandBench> =
        RefCell::new(targets::CommandBench::new("open-floor"));
    static G1: RefCell<targets::CommandBench> =
        RefCell::new(targets::CommandBench::new("bottle-handoff"));
    static SCENES: targets::SceneCorpus = targets::SceneCorpus::load();
}

proptest! {
    #![proptest_config(config(cases()))]

    #[test]
    fn commands_never_panic_nor_put_a_non_finite_number_into_the_world(
        input in strategies::command_input()
    ) {
        let outcome = SERVO.with(|b| b.borrow_mut().check(&input));
        prop_assert!(outcome.clean(), "{outcome:?}");
    }

    #[test]
    fn claim_scripts_keep_one_robot_one_device_and_the_token_rule(
        script in strategies::claim_script()
    ) {
        let outcome = targets::check_claims(&script);
        prop_assert!(outcome.clean(), "{outcome:?}");
    }

    #[test]
    fn episode_starts_pass_only_names_and_bounded_ticks(input in strategies::episode_input()) {
        let outcome = targets::check_episode(&input);
        prop_assert!(outcome.clean(), "{outcome:?}");
    }

    #[test]
    fn render_leases_validate_or_are_refused(input in strategies::lease_input()) {
        let outcome = targets::check_lease(&input);
        prop_assert!(outcome.clean(), "{outcome:?}");
    }

    #[test]
    fn scene_text_and_damaged_scene_files_validate_or_are_refused(
        input in strategies::scene_input(SCENES.with(|c| c.len()))
    ) {
        let outcome = SCENES.with(|c| c.check(&input));
        prop_assert!(outcome.clean(), "{outcome:?}");
    }
}

proptest! {
    #![proptest_config(config((cases() / 10).max(50)))]

    #[test]
    fn commands_into_the_articulated_world_stay_finite(input in strategies::command_input()) {
        let outcome = G1.with(|b| b.borrow_mut().check(&input));
        prop_assert!(outcome.clean(), "{outcome:?}");
    }
}

/// The scene corpus is the real files: a damaged-file target without files would test nothing.
#[test]
fn the_scene_corpus_holds_every_scene_file() {
    let corpus = targets::SceneCorpus::load();
    assert!(corpus.len() >= 7, "{} scene files", corpus.len());
}

/// `mate fuzz`'s runner: counts, catches panics, does not stop.
#[test]
fn the_counted_runner_runs_every_target() {
    for target in mate_fuzz::all() {
        let figures = target.run(20, 1);
        assert_eq!(figures.inputs, 20, "{}", target.name);
        assert!(figures.clean(), "{figures:?}");
    }
    let panicky = mate_fuzz::draw("panics", any::<u8>(), 50, 0, |b| {
        assert!(*b < 200, "a check that panics");
        mate_fuzz::Outcome::REFUSED
    });
    assert_eq!(panicky.inputs, 50);
    assert!(panicky.panics > 0 && panicky.first_failure.is_some());
}
