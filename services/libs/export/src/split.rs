//! Train / validation / test splits by joint episode, deterministic from the episode ids: the
//! episodes are ranked by SHA-256 of their id, the first `train`% go to train, the next `val`%
//! to validation, the rest to test. Every robot of one joint episode lands in the same split,
//! and an episode's split does not depend on the order the files were given in.

use sha2::{Digest, Sha256};

/// Percentages of the three splits (they add up to 100).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Split {
    /// Train share (%).
    pub train: u32,
    /// Validation share (%).
    pub val: u32,
    /// Test share (%).
    pub test: u32,
}

impl Default for Split {
    /// The paper's 90/5/5 (450/25/25 of 500 episodes).
    fn default() -> Self {
        Split {
            train: 90,
            val: 5,
            test: 5,
        }
    }
}

/// Why a split specification is refused.
#[derive(Debug, thiserror::Error)]
#[error("split `{0}` must be TRAIN/VAL/TEST percentages adding up to 100, e.g. 90/5/5")]
pub struct SplitError(pub String);

impl std::str::FromStr for Split {
    type Err = SplitError;
    fn from_str(s: &str) -> Result<Self, SplitError> {
        let parts: Vec<u32> = s
            .split('/')
            .map(|p| p.trim().parse::<u32>())
            .collect::<Result<_, _>>()
            .map_err(|_| SplitError(s.to_owned()))?;
        match parts.as_slice() {
            [train, val, test] if train + val + test == 100 => Ok(Split {
                train: *train,
                val: *val,
                test: *test,
            }),
            _ => Err(SplitError(s.to_owned())),
        }
    }
}

/// Which split an episode is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Part {
    /// Training.
    Train,
    /// Validation.
    Val,
    /// Test.
    Test,
}

impl Part {
    /// LeRobot's split name.
    pub fn name(self) -> &'static str {
        match self {
            Part::Train => "train",
            Part::Val => "val",
            Part::Test => "test",
        }
    }
}

/// The split of each of `ids` (same order).
pub fn assign(ids: &[String], split: Split) -> Vec<Part> {
    let n = ids.len();
    let val = (n * split.val as usize + 50) / 100;
    let test = ((n * split.test as usize + 50) / 100).min(n - val.min(n));
    let train = n - val.min(n) - test;
    let mut ranked: Vec<(Vec<u8>, usize)> = ids
        .iter()
        .enumerate()
        .map(|(i, id)| (Sha256::digest(id.as_bytes()).to_vec(), i))
        .collect();
    ranked.sort();
    let mut out = vec![Part::Train; n];
    for (rank, (_, i)) in ranked.into_iter().enumerate() {
        out[i] = if rank < train {
            Part::Train
        } else if rank < train + val {
            Part::Val
        } else {
            Part::Test
        };
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_500_episodes_split_450_25_25_whatever_their_order() {
        let ids: Vec<String> = (0..500).map(|i| format!("ep-{i:04}")).collect();
        let parts = assign(&ids, Split::default());
        let count = |p| parts.iter().filter(|x| **x == p).count();
        assert_eq!(
            (count(Part::Train), count(Part::Val), count(Part::Test)),
            (450, 25, 25)
        );
        let mut reversed = ids.clone();
        reversed.reverse();
        let again = assign(&reversed, Split::default());
        for (i, id) in reversed.iter().enumerate() {
            let j = ids.iter().position(|x| x == id).unwrap();
            assert_eq!(again[i], parts[j], "{id}");
        }
    }

    #[test]
    fn split_strings_parse_and_must_add_up() {
        assert_eq!("80/10/10".parse::<Split>().unwrap().val, 10);
        assert!("90/5/4".parse::<Split>().is_err());
        assert!("90/10".parse::<Split>().is_err());
        assert_eq!(assign(&["a".into()], Split::default()), vec![Part::Train]);
    }
}
