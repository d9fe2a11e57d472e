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

/// Labels one episode may carry (`EpisodeStart.tags`).
pub const MAX_TAGS: usize = 16;

/// Checks an `EpisodeStart` that came over the network before anything is built for it: its
/// task (unless it is `configured`, the authority's own, which may be a path) and its episode id
/// (unless empty) are names, its tags are at most [`MAX_TAGS`] short labels, and it asks for at most
/// [`mate_proto::domain::MAX_EPISODE_TICKS`] ticks (0: the scene's duration). The reason of a
/// refusal is one line for the control reply.
pub fn check_start(start: &mate_proto::v1::EpisodeStart, configured: &str) -> Result<(), String> {
    if !(start.task.is_empty() || start.task == configured) {
        check_name("task", &start.task).map_err(|e| e.to_string())?;
    }
    if !start.episode_id.is_empty() {
        check_name("episode id", &start.episode_id).map_err(|e| e.to_string())?;
    }
    if start.tags.len() > MAX_TAGS {
        return Err(format!(
            "{} tags; an episode has at most {MAX_TAGS}",
            start.tags.len()
        ));
    }
    for tag in &start.tags {
        let fine = !tag.is_empty()
            && tag.len() <= MAX_NAME_LEN
            && tag.bytes().all(|b| {
                b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.' | b'=' | b':')
            });
        if !fine {
            return Err(format!(
                "tag {:?} must be 1-64 characters of [A-Za-z0-9_.=:-]",
                tag.chars().take(80).collect::<String>()
            ));
        }
    }
    let most = mate_proto::domain::MAX_EPISODE_TICKS;
    if start.ticks > most {
        return Err(format!(
            "{} ticks asked for; an episode runs at most {most}",
            start.ticks
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The recorder sizes what it keeps by the ticks an episode start announces; the authority
    /// started any number (`u64::MAX` included), which no recording could hold whole.
    #[test]
    fn episode_tags_are_short_labels_and_few() {
        use mate_proto::v1::EpisodeStart;
        let with = |tags: &[&str]| EpisodeStart {
            tags: tags.iter().map(|t| (*t).to_owned()).collect(),
            ..Default::default()
        };
        let good = with(&["evaluation", "eval-policy=mate-policy", "stage:place"]);
        assert_eq!(check_start(&good, "t"), Ok(()));
        for bad in ["", "a b", "../x", "é", &"x".repeat(65)] {
            let err = check_start(&with(&[bad]), "t").unwrap_err();
            assert!(err.contains("must be 1-64 characters"), "{bad:?}: {err}");
        }
        let many: Vec<String> = (0..=MAX_TAGS).map(|i| format!("t{i}")).collect();
        let refs: Vec<&str> = many.iter().map(String::as_str).collect();
        assert!(
            check_start(&with(&refs), "t")
                .unwrap_err()
                .contains("at most 16")
        );
    }

    #[test]
    fn an_episode_start_past_the_tick_bound_is_refused() {
        use mate_proto::v1::EpisodeStart;
        let most = mate_proto::domain::MAX_EPISODE_TICKS;
        for ticks in [0, 1, most] {
            let start = EpisodeStart {
                ticks,
                ..Default::default()
            };
            assert_eq!(check_start(&start, "open-floor"), Ok(()), "{ticks}");
        }
        for ticks in [most + 1, 1 << 40, u64::MAX] {
            let start = EpisodeStart {
                ticks,
                ..Default::default()
            };
            let err = check_start(&start, "open-floor").unwrap_err();
            assert!(err.contains("at most"), "{err}");
        }
        let path = EpisodeStart {
            task: "../../etc/passwd".into(),
            ..Default::default()
        };
        assert!(check_start(&path, "open-floor").is_err());
        let own = EpisodeStart {
            task: "/my/own.toml".into(),
            ..Default::default()
        };
        assert_eq!(
            check_start(&own, "/my/own.toml"),
            Ok(()),
            "the configured task"
        );
    }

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
