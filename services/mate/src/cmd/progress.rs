//! Progress bars of the long commands (`render`, `export`, `bench`, `demo --episodes N`, `fuzz`,
//! `eais`, `report` of a folder): drawn on stderr, and only when stderr is a terminal and the
//! command is not printing `--json`, so that scripts, tests and CI logs see no redraws.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;

/// The bar's layout: what, the bar, units done of all, the caller's note, time.
const TEMPLATE: &str = "{msg:>10} [{bar:30}] {pos}/{len} {prefix} ({elapsed}, eta {eta})";

/// A counter's layout (no total to draw a bar against).
const COUNTER_TEMPLATE: &str = "{spinner} {msg} {pos} ({elapsed})";

/// Whether a bar would be drawn: stderr is a terminal and the output is not JSON.
pub fn shown(json: bool) -> bool {
    !json && std::io::stderr().is_terminal()
}

/// A bar of `len` units of `what` (e.g. "frames"), hidden unless [`shown`].
pub fn bar(len: u64, what: &str, json: bool) -> ProgressBar {
    if !shown(json) {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    // The template is a literal, checked by the test below; the default style is the fallback.
    if let Ok(style) = ProgressStyle::with_template(TEMPLATE) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(what.to_owned());
    bar
}

/// A counter of `what` whose total is not known up front, hidden unless [`shown`].
pub fn counter(what: &str, json: bool) -> ProgressBar {
    if !shown(json) {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new_spinner();
    if let Ok(style) = ProgressStyle::with_template(COUNTER_TEMPLATE) {
        bar.set_style(style);
    }
    bar.set_message(what.to_owned());
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    bar
}

#[cfg(test)]
mod tests {
    #[test]
    fn json_output_never_draws_a_bar() {
        assert!(!super::shown(true));
        let bar = super::bar(10, "frames", true);
        assert!(bar.is_hidden());
        bar.inc(3);
        assert_eq!(bar.position(), 3, "a hidden bar still counts");
    }

    #[test]
    fn the_template_parses() {
        for template in [super::TEMPLATE, super::COUNTER_TEMPLATE] {
            assert!(
                indicatif::ProgressStyle::with_template(template).is_ok(),
                "{template}"
            );
        }
        assert!(super::counter("chunks", true).is_hidden());
    }
}
