//! Test support for the independent Python reference (`tests/eais_reference/eais_ref.py`):
//! the JSON input it reads and a comparison of two manifests.
//!
//! Input format: `{"episodes": [{"episode": id, "scene": [[..] per frame],
//! "robots": [{"base": [[x, y, z, yaw] ..], "body": [[29] ..], "hands": [[14] ..],
//! "contact": [0/1 ..]}]}]}`, the yaw raw as in [`crate::RobotSignals`].

use std::collections::BTreeMap;

use serde_json::{Value, json};

use crate::manifest::{EpisodeEntry, Manifest};
use crate::signals::EpisodeSignals;

/// The reference implementation's JSON input for `episodes` (f64 values print exactly, so the
/// reference reads the same numbers). A scene without variables is written as one empty row
/// per frame.
pub fn signals_to_reference_json(episodes: &[EpisodeSignals]) -> Value {
    let episodes: Vec<Value> = episodes
        .iter()
        .map(|e| {
            let frames = e.frames();
            let scene: Vec<Value> = if e.scene.is_empty() {
                vec![json!([]); frames]
            } else {
                e.scene.iter().map(|row| json!(row)).collect()
            };
            let robots: Vec<Value> = e
                .robots
                .iter()
                .map(|r| {
                    json!({
                        "base": r.base.iter().map(|x| json!(x.as_slice())).collect::<Vec<_>>(),
                        "body": r.body.iter().map(|x| json!(x.as_slice())).collect::<Vec<_>>(),
                        "hands": r.hands.iter().map(|x| json!(x.as_slice())).collect::<Vec<_>>(),
                        "contact": r.contact.iter().map(|&c| u8::from(c)).collect::<Vec<_>>(),
                    })
                })
                .collect();
            json!({"episode": e.episode_id, "scene": scene, "robots": robots})
        })
        .collect();
    json!({ "episodes": episodes })
}

/// How two manifests of the same dataset agree.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Comparison {
    /// (episode, robot) entries present in both.
    pub entries: usize,
    /// Entries present in only one of them.
    pub entries_missing: usize,
    /// Eligible starts of the common entries (from the first manifest).
    pub candidates: usize,
    /// Eligible starts with the same multiplicity in both (a start absent from `windows`
    /// has multiplicity 0).
    pub identical_multiplicities: usize,
    /// Windows (w > 0) in either manifest.
    pub windows: usize,
    /// Windows present in both with the same category and `w` within 1e-9 (relative).
    pub identical_windows: usize,
    /// The largest relative difference of `w` over windows present in both.
    pub max_w_rel_diff: f64,
    /// Whether every common entry has the same event list.
    pub events_identical: bool,
    /// Events over the common entries of the first manifest.
    pub events: usize,
    /// Common entries whose `frames`, `eligible`, `positive`, `draws` or `alpha` differ.
    pub header_mismatches: usize,
    /// The largest relative difference of the eight activity scales.
    pub scales_max_rel_diff: f64,
    /// The first differences found, described (at most 30).
    pub differences: Vec<String>,
}

impl Comparison {
    /// `identical_multiplicities / candidates` (1 when there is no candidate).
    pub fn multiplicity_agreement(&self) -> f64 {
        if self.candidates == 0 {
            1.0
        } else {
            self.identical_multiplicities as f64 / self.candidates as f64
        }
    }

    fn note(&mut self, text: String) {
        if self.differences.len() < 30 {
            self.differences.push(text);
        }
    }
}

fn rel_diff(a: f64, b: f64) -> f64 {
    let scale = a.abs().max(b.abs());
    if scale == 0.0 {
        0.0
    } else {
        (a - b).abs() / scale
    }
}

/// Compares manifest `a` with manifest `b` entry by entry (matched on episode id and robot).
pub fn compare_manifests(a: &Manifest, b: &Manifest) -> Comparison {
    let mut c = Comparison {
        events_identical: true,
        ..Comparison::default()
    };
    let sa = [a.scales.velocity, a.scales.displacement];
    let sb = [b.scales.velocity, b.scales.displacement];
    for (x, y) in sa.iter().zip(&sb) {
        for (p, q) in [
            (x.base, y.base),
            (x.body, y.body),
            (x.hands, y.hands),
            (x.scene, y.scene),
        ] {
            c.scales_max_rel_diff = c.scales_max_rel_diff.max(rel_diff(p, q));
        }
    }
    let index = |m: &Manifest| -> BTreeMap<(String, usize), usize> {
        m.episodes
            .iter()
            .enumerate()
            .map(|(i, e)| ((e.episode.clone(), e.robot), i))
            .collect()
    };
    let (ia, ib) = (index(a), index(b));
    c.entries_missing = ia.keys().filter(|k| !ib.contains_key(*k)).count()
        + ib.keys().filter(|k| !ia.contains_key(*k)).count();
    for (key, &i) in &ia {
        let Some(&j) = ib.get(key) else { continue };
        compare_entry(&a.episodes[i], &b.episodes[j], &mut c);
    }
    c
}

fn compare_entry(x: &EpisodeEntry, y: &EpisodeEntry, c: &mut Comparison) {
    let name = format!("{} robot {}", x.episode, x.robot);
    c.entries += 1;
    c.candidates += x.eligible;
    c.events += x.events.len();
    if x.frames != y.frames
        || x.eligible != y.eligible
        || x.positive != y.positive
        || x.draws != y.draws
        || x.alpha != y.alpha
    {
        c.header_mismatches += 1;
        c.note(format!(
            "{name}: header (T, N, K, M, alpha) ({}, {}, {}, {}, {}) vs ({}, {}, {}, {}, {})",
            x.frames,
            x.eligible,
            x.positive,
            x.draws,
            x.alpha,
            y.frames,
            y.eligible,
            y.positive,
            y.draws,
            y.alpha
        ));
    }
    if x.events != y.events {
        c.events_identical = false;
        c.note(format!("{name}: events {:?} vs {:?}", x.events, y.events));
    }
    let wa: BTreeMap<usize, _> = x.windows.iter().map(|w| (w.t, w)).collect();
    let wb: BTreeMap<usize, _> = y.windows.iter().map(|w| (w.t, w)).collect();
    for t in 0..x.eligible {
        let ma = wa.get(&t).map_or(0, |w| w.m);
        let mb = wb.get(&t).map_or(0, |w| w.m);
        if ma == mb {
            c.identical_multiplicities += 1;
        } else {
            c.note(format!("{name}: t={t} m {ma} vs {mb}"));
        }
    }
    let mut union: Vec<usize> = wa.keys().chain(wb.keys()).copied().collect();
    union.sort_unstable();
    union.dedup();
    c.windows += union.len();
    for t in union {
        match (wa.get(&t), wb.get(&t)) {
            (Some(p), Some(q)) => {
                let d = rel_diff(p.w, q.w);
                c.max_w_rel_diff = c.max_w_rel_diff.max(d);
                if p.category == q.category && d <= 1e-9 {
                    c.identical_windows += 1;
                } else {
                    c.note(format!(
                        "{name}: t={t} window ({}, {:?}) vs ({}, {:?})",
                        p.w, p.category, q.w, q.category
                    ));
                }
            }
            (p, _) => c.note(format!(
                "{name}: t={t} window only in {}",
                if p.is_some() {
                    "the first"
                } else {
                    "the second"
                }
            )),
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::{Params, compute_manifest, synthetic};

    #[test]
    fn a_manifest_agrees_with_itself_and_the_json_has_the_input_layout() {
        let eps = synthetic::dataset(3, 2, 300);
        let m = compute_manifest(&eps, &Params::default()).unwrap();
        let c = compare_manifests(&m, &m);
        assert_eq!(c.entries, 4);
        assert_eq!(c.identical_multiplicities, c.candidates);
        assert_eq!(c.identical_windows, c.windows);
        assert!(c.events_identical);
        assert!(c.differences.is_empty());
        let json = signals_to_reference_json(&eps);
        let e0 = &json["episodes"][0];
        assert_eq!(e0["episode"], eps[0].episode_id.as_str());
        assert_eq!(e0["robots"][1]["body"][0].as_array().unwrap().len(), 29);
        assert_eq!(e0["scene"].as_array().unwrap().len(), eps[0].frames());
        // A perturbed copy is detected.
        let mut other = m.clone();
        if let Some(w) = other.episodes[0].windows.first_mut() {
            w.m += 1;
        }
        other.episodes[1].events.clear();
        let d = compare_manifests(&m, &other);
        assert!(d.identical_multiplicities < d.candidates || m.episodes[0].windows.is_empty());
        assert_eq!(d.events_identical, m.episodes[1].events.is_empty());
    }
}
