//! Automatic events of one robot (spec §3): debounced contact acquisition and release, robot-
//! and scene-motion onsets, dominant-group changes, then the merge and the suppression.

use crate::manifest::{Event, EventKind};
use crate::params::Params;

/// Debounces the raw contact flags (spec §3): `c(0) = contact(0)`; for `t >= 1`, `c(t)` takes
/// `contact(t)` only when it differs from `c(t-1)` and `contact` keeps that value on every frame
/// of `t..min(t+persistence-1, T-1)`; otherwise `c(t) = c(t-1)`.
pub(crate) fn debounce(contact: &[bool], persistence: usize) -> Vec<bool> {
    let frames = contact.len();
    let mut c = Vec::with_capacity(frames);
    let Some(&first) = contact.first() else {
        return c;
    };
    c.push(first);
    let mut state = first;
    for t in 1..frames {
        let value = contact[t];
        if value != state {
            let end = (t + persistence - 1).min(frames - 1);
            if contact[t..=end].iter().all(|&x| x == value) {
                state = value;
            }
        }
        c.push(state);
    }
    c
}

/// Onsets of a signal (spec §3): `t >= 1` with `x(t-1) < threshold`, `x >= threshold` on every
/// frame of `t..t+persistence-1` (all inside the episode), and at least `refractory` frames
/// since the last accepted onset (`t - last >= refractory`).
fn onsets(x: &[f64], threshold: f64, params: &Params, kind: EventKind, out: &mut Vec<Event>) {
    let frames = x.len();
    let p = params.persistence;
    let mut last: Option<usize> = None;
    for t in 1..frames {
        if t + p > frames {
            break;
        }
        if x[t - 1] < threshold
            && x[t..t + p].iter().all(|&v| v >= threshold)
            && last.is_none_or(|l| t - l >= params.refractory)
        {
            out.push(Event { frame: t, kind });
            last = Some(t);
        }
    }
}

/// Dominant-group changes (spec §3). Interpretation: "`a_i >= 0.40` and `dom_i` constant on
/// `t..t+2`" is read as both conditions holding on every frame of `t..t+persistence-1`, all
/// inside the episode (the persistence check of the onsets); `dom_i(t)` must differ from
/// `dom_i` at the latest frame before `t` with `a_i >= 0.40` (no change without such a frame);
/// and at least `refractory` frames since the last accepted change.
fn group_changes(a: &[f64], dom: &[u8], params: &Params, out: &mut Vec<Event>) {
    let frames = a.len();
    let p = params.persistence;
    let threshold = params.robot_onset_threshold;
    let mut last_active_dom: Option<u8> = None;
    let mut last: Option<usize> = None;
    for t in 0..frames {
        if t + p <= frames
            && let Some(previous) = last_active_dom
            && a[t..t + p].iter().all(|&v| v >= threshold)
            && dom[t..t + p].iter().all(|&d| d == dom[t])
            && dom[t] != previous
            && last.is_none_or(|l| t - l >= params.refractory)
        {
            out.push(Event {
                frame: t,
                kind: EventKind::GroupChange,
            });
            last = Some(t);
        }
        if a[t] >= threshold {
            last_active_dom = Some(dom[t]);
        }
    }
}

/// Every raw event of one robot, before the merge.
pub(crate) fn raw_events(
    contact: &[bool],
    a: &[f64],
    dom: &[u8],
    scene_activity: &[f64],
    params: &Params,
) -> Vec<Event> {
    let mut out = Vec::new();
    let c = debounce(contact, params.persistence);
    for t in 1..c.len() {
        match (c[t - 1], c[t]) {
            (false, true) => out.push(Event {
                frame: t,
                kind: EventKind::Acquisition,
            }),
            (true, false) => out.push(Event {
                frame: t,
                kind: EventKind::Release,
            }),
            _ => {}
        }
    }
    onsets(
        scene_activity,
        params.scene_onset_threshold,
        params,
        EventKind::SceneOnset,
        &mut out,
    );
    onsets(
        a,
        params.robot_onset_threshold,
        params,
        EventKind::RobotOnset,
        &mut out,
    );
    group_changes(a, dom, params, &mut out);
    out
}

/// Merge and suppression (spec §3): sort by frame; a cluster starts at an event and takes every
/// following event at most `merge_window` frames after the cluster's first event; each cluster
/// becomes its highest-priority member (ties: earliest). Then every merged event that has a
/// merged event of higher priority 1..=`suppress_window` frames after it is removed (the test
/// looks at the merged list, so removals do not cascade into one another).
pub(crate) fn merge_and_suppress(mut events: Vec<Event>, params: &Params) -> Vec<Event> {
    // Stable sort; on one frame the higher priority first (only one event of a kind per frame).
    events.sort_by_key(|e| (e.frame, std::cmp::Reverse(e.kind.priority())));
    let mut merged: Vec<Event> = Vec::with_capacity(events.len());
    let mut i = 0;
    while i < events.len() {
        let first = events[i].frame;
        let mut best = events[i];
        let mut j = i + 1;
        while j < events.len() && events[j].frame <= first + params.merge_window {
            if events[j].kind.priority() > best.kind.priority() {
                best = events[j];
            }
            j += 1;
        }
        merged.push(best);
        i = j;
    }
    let keep: Vec<bool> = merged
        .iter()
        .enumerate()
        .map(|(k, e)| {
            !merged[k + 1..]
                .iter()
                .take_while(|f| f.frame <= e.frame + params.suppress_window)
                .any(|f| f.frame > e.frame && f.kind.priority() > e.kind.priority())
        })
        .collect();
    merged
        .into_iter()
        .zip(keep)
        .filter_map(|(e, k)| k.then_some(e))
        .collect()
}

/// The robot's event list (spec §3).
pub(crate) fn robot_events(
    contact: &[bool],
    a: &[f64],
    dom: &[u8],
    scene_activity: &[f64],
    params: &Params,
) -> Vec<Event> {
    merge_and_suppress(raw_events(contact, a, dom, scene_activity, params), params)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn ev(frame: usize, kind: EventKind) -> Event {
        Event { frame, kind }
    }

    fn flags(s: &str) -> Vec<bool> {
        s.chars().map(|c| c == '1').collect()
    }

    #[test]
    fn flickering_contact_is_debounced() {
        // A one- and a two-frame blip are ignored; a three-frame change is taken.
        let raw = flags("0001001100111110110000");
        let c = debounce(&raw, 3);
        assert_eq!(c, flags("0000000000111111110000"));
        let p = Params::default();
        let a = vec![0.0; raw.len()];
        let dom = vec![0; raw.len()];
        let events = raw_events(&raw, &a, &dom, &a, &p);
        assert_eq!(
            events,
            vec![ev(10, EventKind::Acquisition), ev(18, EventKind::Release)]
        );
    }

    #[test]
    fn contact_change_at_the_episode_end_needs_only_the_remaining_frames() {
        // The last frame alone is enough when it is the end of the episode.
        assert_eq!(debounce(&flags("00001"), 3), flags("00001"));
        assert_eq!(debounce(&flags("000010"), 3), flags("000000"));
        assert_eq!(debounce(&flags("100"), 3), flags("100"));
        assert_eq!(debounce(&flags("1000"), 3), flags("1000"));
    }

    #[test]
    fn onsets_need_persistence_and_respect_the_refractory_interval() {
        let p = Params::default();
        let mut a = vec![0.0; 80];
        // Onset at 5 (5..=7 above). A dip at 10 and return at 11 is within the refractory.
        for v in &mut a[5..10] {
            *v = 0.5;
        }
        for v in &mut a[11..20] {
            *v = 0.5;
        }
        // A two-frame burst at 40 lacks persistence; a burst at 50 is accepted.
        a[40] = 0.5;
        a[41] = 0.5;
        for v in &mut a[50..53] {
            *v = 0.5;
        }
        // Needs all three frames inside the episode.
        a[78] = 0.5;
        a[79] = 0.5;
        let mut out = Vec::new();
        onsets(&a, 0.40, &p, EventKind::RobotOnset, &mut out);
        assert_eq!(
            out,
            vec![ev(5, EventKind::RobotOnset), ev(50, EventKind::RobotOnset)]
        );
        // Exactly 25 frames after the last accepted onset is enough.
        let mut b = vec![0.0; 60];
        for v in &mut b[1..4] {
            *v = 0.5;
        }
        for v in &mut b[26..29] {
            *v = 0.5;
        }
        out.clear();
        onsets(&b, 0.40, &p, EventKind::RobotOnset, &mut out);
        assert_eq!(
            out,
            vec![ev(1, EventKind::RobotOnset), ev(26, EventKind::RobotOnset)]
        );
    }

    #[test]
    fn group_change_compares_with_the_last_active_frame() {
        let p = Params::default();
        let mut a = vec![0.5; 60];
        let mut dom = vec![1u8; 60];
        // Idle gap 20..30, then the hands dominate: a change at 30 against frame 19 (body).
        for v in &mut a[20..30] {
            *v = 0.1;
        }
        for d in &mut dom[20..60] {
            *d = 2;
        }
        // Frame 0 has no earlier active frame: no change there.
        let mut out = Vec::new();
        group_changes(&a, &dom, &p, &mut out);
        assert_eq!(out, vec![ev(30, EventKind::GroupChange)]);
        // A one-frame switch of the dominant group is not persistent, but the frame after it
        // differs from "the last earlier frame where a_i >= 0.40" (the blip): the spec's literal
        // rule reports the switch back as a change.
        let mut dom2 = vec![0u8; 60];
        dom2[10] = 1;
        out.clear();
        group_changes(&[0.5; 60], &dom2, &p, &mut out);
        assert_eq!(out, vec![ev(11, EventKind::GroupChange)]);
    }

    #[test]
    fn nearby_events_merge_into_the_highest_priority_member() {
        let p = Params::default();
        let raw = vec![
            ev(100, EventKind::RobotOnset),
            ev(102, EventKind::Acquisition),
            ev(103, EventKind::GroupChange),
            // 104 is 4 frames after 100: a new cluster.
            ev(104, EventKind::SceneOnset),
        ];
        let merged = merge_and_suppress(raw, &p);
        // The scene onset at 104 (priority 3) follows the acquisition (priority 5) and does
        // not suppress it; the acquisition has nothing of higher priority after it.
        assert_eq!(
            merged,
            vec![
                ev(102, EventKind::Acquisition),
                ev(104, EventKind::SceneOnset)
            ]
        );
    }

    #[test]
    fn low_priority_event_before_a_higher_one_is_suppressed() {
        let p = Params::default();
        let raw = vec![
            ev(200, EventKind::GroupChange),
            ev(210, EventKind::Release),
            // 11 frames before a higher one: kept.
            ev(300, EventKind::RobotOnset),
            ev(311, EventKind::SceneOnset),
            // Suppression does not cascade: 400 is removed by 405, 405 by 412, both removed.
            ev(400, EventKind::GroupChange),
            ev(405, EventKind::RobotOnset),
            ev(412, EventKind::Acquisition),
        ];
        let merged = merge_and_suppress(raw, &p);
        assert_eq!(
            merged,
            vec![
                ev(210, EventKind::Release),
                ev(300, EventKind::RobotOnset),
                ev(311, EventKind::SceneOnset),
                ev(412, EventKind::Acquisition),
            ]
        );
    }
}
