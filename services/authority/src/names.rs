//! Names that come over the network and become parts of file paths: a task name becomes
//! `sim-scenes/<task>.toml`, an episode id the recorder's `<episode>.mcap`.
//!
//! A name is an identifier: 1 to [`MAX_NAME_LEN`] ASCII letters, digits, `-`, `_` and `.`, not
//! starting with `.` and without `..`: no path separator, no parent folder, no hidden file, and
//! always one key chunk of `mate-keyspace`. Anything else is refused with the reason.

/// Longest name (bytes): a key chunk's bound in `mate-keyspace`.
pub const MAX_NAME_LEN: usize = 64;

/// Why a name is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what} `{shown}` is not a name: {why}")]
pub struct NameError {
    /// What the name names (`task`, `episode id`).
    pub what: &'static str,
    /// The refused value, cut to [`MAX_NAME_LEN`] characters and with control characters
    /// escaped, so that the reason stays one short line.
    pub shown: String,
    /// Which rule it breaks.
    pub why: &'static str,
}

/// Checks that `value` is an identifier (see the module documentation).
pub fn check_name(what: &'static str, value: &str) -> Result<(), NameError> {
    let why = if value.is_empty() {
        Some("it is empty")
    } else if value.len() > MAX_NAME_LEN {
        Some("it is longer than 64 bytes")
    } else if let Some(bad) = value
        .bytes()
        .find(|b| !(b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.')))
    {
        Some(if matches!(bad, b'/' | b'\\') {
            "it holds a path separator"
        } else {
            "only ASCII letters, digits, `-`, `_` and `.` are allowed"
        })
    } else if value.starts_with('.') {
        Some("it starts with `.`")
    } else if value.contains("..") {
        Some("it holds `..`")
    } else {
        None
    };
    match why {
        None => Ok(()),
        Some(why) => Err(NameError {
            what,
            shown: value
                .chars()
                .take(MAX_NAME_LEN)
                .flat_map(char::escape_debug)
                .collect(),
            why,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identifiers_pass_and_paths_do_not() {
        for ok in ["open-floor", "bench-8", "e2e_1", "run.3", "a.b-c_d"] {
            assert_eq!(check_name("task", ok), Ok(()), "{ok}");
        }
        for (bad, why) in [
            ("", "it is empty"),
            ("..", "it starts with `.`"),
            (".hidden", "it starts with `.`"),
            ("a..b", "it holds `..`"),
            ("../x", "it holds a path separator"),
            ("/etc/passwd", "it holds a path separator"),
            ("a\\b", "it holds a path separator"),
            (
                "a b",
                "only ASCII letters, digits, `-`, `_` and `.` are allowed",
            ),
            (
                "é",
                "only ASCII letters, digits, `-`, `_` and `.` are allowed",
            ),
            (
                "a\nb",
                "only ASCII letters, digits, `-`, `_` and `.` are allowed",
            ),
        ] {
            assert_eq!(
                check_name("task", bad).map_err(|e| e.why),
                Err(why),
                "{bad:?}"
            );
        }
        let long = "x".repeat(MAX_NAME_LEN + 1);
        let err = check_name("episode id", &long).unwrap_err();
        assert_eq!(err.why, "it is longer than 64 bytes");
        assert_eq!(err.shown.len(), MAX_NAME_LEN);
        assert!(err.to_string().starts_with("episode id `x"));
        assert_eq!(check_name("task", &"x".repeat(MAX_NAME_LEN)), Ok(()));
    }
}
