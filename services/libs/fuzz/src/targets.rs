//! The checks: each runs one input through the real code path and says what happened
//! ([`crate::Outcome`]); a panic is the runner's to catch.

use crate::Outcome;
use crate::strategies::{
    ClaimOp, CommandCase, CommandInput, Damage, EpisodeInput, HeldPick, LeaseInput, SceneInput,
    TokenPick,
};
use mate_authority::claims::{ClaimError, Claims};
use mate_authority::inbox::{Inbox, Offered};
use mate_authority::names::{MAX_NAME_LEN, check_start};
use mate_proto::v1;
use mate_world::World;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Counts the non-finite numbers in a value's `Debug` text (`NaN`, `inf`, `-inf` standing as
/// numbers; the contents of quoted strings are skipped).
pub fn non_finite_in(shown: &str) -> u64 {
    // The text outside string literals, each literal left as `""`.
    let mut bare = String::with_capacity(shown.len());
    let mut chars = shown.chars();
    while let Some(c) = chars.next() {
        bare.push(c);
        if c == '"' {
            while let Some(inner) = chars.next() {
                match inner {
                    '\\' => {
                        chars.next();
                    }
                    '"' => {
                        bare.push('"');
                        break;
                    }
                    _ => {}
                }
            }
        }
    }
    let bytes = bare.as_bytes();
    let mut count = 0;
    for word in ["NaN", "inf"] {
        let mut from = 0;
        while let Some(at) = bare[from..].find(word) {
            let start = from + at;
            let end = start + word.len();
            let before = start.checked_sub(1).map(|i| bytes[i]);
            let after = bytes.get(end).copied();
            let opens = matches!(before, None | Some(b' ' | b'-' | b'[' | b'(' | b':'));
            let closes = matches!(after, None | Some(b',' | b' ' | b']' | b')' | b'}'));
            if opens && closes {
                count += 1;
            }
            from = end;
        }
    }
    count
}

/// A world, with both robots claimed, that accepted commands drive.
pub struct CommandBench {
    world: Box<dyn World>,
    claims: Claims,
    token: [u8; 16],
    legacy: u64,
    steps: u64,
}

/// Steps between two resets of the bench's world (a long run of hostile commands, bounded).
const STEPS_PER_RESET: u64 = 200;

impl CommandBench {
    /// The world of scene `task` (under `sim-scenes/`), robot 0 claimed by `dev0`, robot 1 by
    /// `dev1`.
    ///
    /// # Panics
    /// When the scene cannot be loaded or the OS RNG fails: the bench cannot run at all.
    pub fn new(task: &str) -> Self {
        let world = mate_world::open_world(task, 1).expect("the bench's scene loads");
        let count = world.robot_count() as u32;
        let mut claims = Claims::new();
        let now = Instant::now();
        let token = claims
            .claim(Ok(()), 0, count, "dev0", "fuzz", &[], now)
            .expect("robot 0 claimed");
        if count > 1 {
            claims
                .claim(Ok(()), 1, count, "dev1", "fuzz", &[], now)
                .expect("robot 1 claimed");
        }
        Self {
            world,
            claims,
            token: token.bytes(),
            legacy: token.legacy(),
            steps: 0,
        }
    }

    /// The wire bytes of a built command with its token filled in and its padding appended.
    fn encode(&self, case: &CommandCase) -> Vec<u8> {
        let mut command = case.command.clone();
        match &case.token {
            TokenPick::Right => command.claim_token_v2 = self.token.to_vec(),
            TokenPick::Empty => {}
            TokenPick::Flipped(byte, bit) => {
                let mut t = self.token;
                t[usize::from(*byte) % 16] ^= 1 << (bit % 8);
                command.claim_token_v2 = t.to_vec();
            }
            TokenPick::Half => command.claim_token_v2 = self.token[..8].to_vec(),
            TokenPick::Legacy => command.claim_token = self.legacy,
            TokenPick::Bytes(b) => command.claim_token_v2 = b.clone(),
        }
        let mut bytes = mate_codec::encode(&command);
        if case.padding > 0 {
            // An unknown length-delimited field 15: decoders skip it; nothing may keep it.
            bytes.push((15 << 3) | 2);
            let mut len = case.padding as u64;
            loop {
                let low = (len & 0x7f) as u8;
                len >>= 7;
                if len == 0 {
                    bytes.push(low);
                    break;
                }
                bytes.push(low | 0x80);
            }
            bytes.resize(bytes.len() + case.padding, 0xEE);
        }
        bytes
    }

    /// Offers one input to a fresh inbox; an accepted command is applied and the world stepped.
    pub fn check(&mut self, input: &CommandInput) -> Outcome {
        let (bytes, key_robot, next_tick) = match input {
            CommandInput::Bytes(b) => (b.clone(), Some(0), 1),
            CommandInput::Built(case) => (self.encode(case), case.key_robot, case.next_tick),
            CommandInput::Damaged(case, damage) => {
                let mut bytes = self.encode(case);
                if !bytes.is_empty() {
                    let len = bytes.len();
                    for (at, value) in damage {
                        bytes[at % len] = *value;
                    }
                }
                (bytes, case.key_robot, case.next_tick)
            }
        };
        let decoded = mate_codec::decode_untagged::<v1::Command>(&bytes).ok();
        let mut inbox = Inbox::new(self.world.robot_count(), 12);
        inbox.start_episode();
        let offered = inbox.offer(key_robot, decoded.as_ref(), &self.claims, next_tick);
        let (Ok(Offered::Accepted), Some(command)) = (offered, decoded) else {
            return Outcome::REFUSED;
        };
        let mut outcome = Outcome {
            accepted: true,
            ..Outcome::default()
        };
        let robot = command.robot_index;
        // What was accepted is the claim's, whole token and device included, for its key.
        let own = self.claims.get(robot).is_some_and(|c| {
            c.device_id == command.device_id && c.token.matches(&command.claim_token_v2)
        });
        if !own || key_robot != Some(robot) {
            outcome.violations += 1;
        }
        // What the history and the recorder keep carries no token.
        match mate_proto::domain::recorded_command(&command) {
            Some(kept) if kept.claim_token == 0 && kept.claim_token_v2.is_empty() => {}
            _ => outcome.violations += 1,
        }
        let selection = inbox.select(robot, command.target_tick, true);
        let applied = match &selection.command {
            Some(body) => self.world.apply(robot as usize, body).is_ok(),
            None => self.world.hold(robot as usize).is_ok(),
        };
        if !applied {
            outcome.violations += 1;
        }
        self.world.step(mate_proto::DEFAULT_PERIOD_SECS);
        self.steps += 1;
        for r in 0..self.world.robot_count() {
            if let Ok(state) = self.world.robot_state(r) {
                outcome.non_finite += non_finite_in(&format!("{state:?}"));
            }
        }
        outcome.non_finite += non_finite_in(&format!("{:?}", self.world.world_state()));
        if self.steps.is_multiple_of(STEPS_PER_RESET) || outcome.non_finite > 0 {
            self.world.reset(self.steps);
        }
        outcome
    }
}

/// Runs a claims script on a fresh table (2 robots, 10 s lease) and checks after every
/// operation: a claim is granted exactly when the robot is free (or its lease ran out) or its
/// own device shows its token, and the device drives no other robot; a leave succeeds exactly
/// with the claim's device and token; no device holds two robots.
pub fn check_claims(script: &[ClaimOp]) -> Outcome {
    const COUNT: u32 = 2;
    const DEVICES: [&str; 3] = ["dev-a", "dev-b", "dev-c"];
    let lease = Duration::from_secs(10);
    let mut claims = Claims::with_lease(lease);
    let mut now = Instant::now();
    let mut issued: Vec<[u8; 16]> = Vec::new();
    let mut outcome = Outcome::default();
    let live = |c: &mate_authority::claims::Claim, now: Instant| {
        now.saturating_duration_since(c.renewed) <= lease
    };
    for op in script {
        match op {
            ClaimOp::Claim {
                robot,
                device,
                token,
                session_ok,
            } => {
                let device = DEVICES[usize::from(*device) % DEVICES.len()];
                let held = resolve(token, &issued, &claims);
                let before = claims.get(*robot).filter(|c| live(c, now)).cloned();
                let busy = claims.robots().any(|r| {
                    r != *robot
                        && claims
                            .get(r)
                            .is_some_and(|c| c.device_id == device && live(c, now))
                });
                let session = if *session_ok {
                    Ok(())
                } else {
                    Err(ClaimError::WrongSession {
                        got: "elsewhere".into(),
                        ours: "fuzz".into(),
                    })
                };
                let result = claims.claim(session, *robot, COUNT, device, "op", &held, now);
                let allowed = *session_ok
                    && *robot < COUNT
                    && !busy
                    && before
                        .as_ref()
                        .is_none_or(|c| c.device_id == device && c.token.matches(&held));
                match result {
                    Ok(t) => {
                        outcome.accepted = true;
                        issued.push(t.bytes());
                        let bound = claims
                            .get(*robot)
                            .is_some_and(|c| c.token == t && c.device_id == device);
                        if !allowed || !bound {
                            outcome.violations += 1;
                        }
                    }
                    Err(_) if allowed => outcome.violations += 1,
                    Err(_) => {}
                }
            }
            ClaimOp::Leave {
                robot,
                device,
                token,
            } => {
                let device = DEVICES[usize::from(*device) % DEVICES.len()];
                let held = resolve(token, &issued, &claims);
                let should = claims
                    .get(*robot)
                    .is_some_and(|c| c.device_id == device && c.token.matches(&held));
                if claims.leave(*robot, device, &held) != should {
                    outcome.violations += 1;
                }
            }
            ClaimOp::Wire(bytes) => {
                if let Ok(req) = mate_codec::decode_untagged::<v1::ClaimRequest>(bytes) {
                    let session = if req.session == "fuzz" {
                        Ok(())
                    } else {
                        Err(ClaimError::WrongSession {
                            got: req.session.clone(),
                            ours: "fuzz".into(),
                        })
                    };
                    let result = claims.claim(
                        session,
                        req.robot_index,
                        COUNT,
                        &req.device_id,
                        &req.operator,
                        &req.claim_token_v2,
                        now,
                    );
                    if let Ok(t) = result {
                        outcome.accepted = true;
                        issued.push(t.bytes());
                    }
                }
            }
            ClaimOp::Renew(robot) => claims.renew(*robot, now),
            ClaimOp::Wait(secs) => now += Duration::from_secs(u64::from(*secs)),
        }
        let mut devices = BTreeSet::new();
        for robot in claims.robots() {
            let device = claims.get(robot).map(|c| c.device_id.clone());
            if robot >= COUNT || !devices.insert(device) {
                outcome.violations += 1;
            }
        }
    }
    outcome
}

fn resolve(pick: &HeldPick, issued: &[[u8; 16]], claims: &Claims) -> Vec<u8> {
    match pick {
        HeldPick::Empty => Vec::new(),
        HeldPick::Issued(n) if !issued.is_empty() => issued[n % issued.len()].to_vec(),
        HeldPick::Issued(_) => Vec::new(),
        HeldPick::CurrentOf(robot) => claims
            .get(*robot)
            .map(|c| c.token.bytes().to_vec())
            .unwrap_or_default(),
        HeldPick::Bytes(b) => b.clone(),
    }
}

fn is_name(value: &str) -> bool {
    !value.is_empty()
        && value.len() <= MAX_NAME_LEN
        && !value.starts_with('.')
        && !value.contains("..")
        && value
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.'))
}

/// The authority's own task in the episode target.
const CONFIGURED_TASK: &str = "open-floor";

/// Checks an episode control message as the authority does before it builds anything: a start
/// it accepts names only names (or its own task) and at most `MAX_EPISODE_TICKS` ticks; a
/// refusal's reason is one short line.
pub fn check_episode(input: &EpisodeInput) -> Outcome {
    let start = match input {
        EpisodeInput::Bytes(bytes) => {
            match mate_codec::decode_untagged::<v1::EpisodeControl>(bytes) {
                Ok(v1::EpisodeControl {
                    action: Some(v1::episode_control::Action::Start(start)),
                }) => start,
                Ok(v1::EpisodeControl { action: Some(_) }) => {
                    return Outcome {
                        accepted: true,
                        ..Outcome::default()
                    };
                }
                _ => return Outcome::REFUSED,
            }
        }
        EpisodeInput::Start(start) => start.clone(),
    };
    let _ = mate_authority::mode_of(start.mode);
    match check_start(&start, CONFIGURED_TASK) {
        Ok(()) => {
            let task_ok =
                start.task.is_empty() || start.task == CONFIGURED_TASK || is_name(&start.task);
            let id_ok = start.episode_id.is_empty() || is_name(&start.episode_id);
            let ticks_ok = start.ticks <= mate_proto::domain::MAX_EPISODE_TICKS;
            Outcome {
                accepted: true,
                non_finite: 0,
                violations: u64::from(!(task_ok && id_ok && ticks_ok)),
            }
        }
        Err(reason) => Outcome {
            accepted: false,
            non_finite: 0,
            violations: u64::from(reason.contains('\n') || reason.len() > 400),
        },
    }
}

/// Checks a render lease as a renderer does before it renders: what validates holds at most
/// `MAX_CAMERAS` cameras and `MAX_FRAMES` frames, each of a camera and a world it carries.
pub fn check_lease(input: &LeaseInput) -> Outcome {
    let wire = match input {
        LeaseInput::Bytes(bytes) => match mate_codec::decode_untagged::<v1::RenderLease>(bytes) {
            Ok(wire) => wire,
            Err(_) => return Outcome::REFUSED,
        },
        LeaseInput::Built(wire) => wire.as_ref().clone(),
    };
    match mate_renderer::offline::Lease::try_from(wire) {
        Ok(lease) => {
            let cameras = lease.setup.cameras.len();
            let bounded = lease.frames.len() <= mate_renderer::offline::MAX_FRAMES
                && (1..=mate_renderer::offline::MAX_CAMERAS).contains(&cameras)
                && lease
                    .frames
                    .iter()
                    .all(|f| f.camera < cameras && lease.worlds.contains_key(&f.tick));
            Outcome {
                accepted: true,
                non_finite: non_finite_in(&format!("{:?}", lease.setup)),
                violations: u64::from(!bounded),
            }
        }
        Err(err) => {
            let _ = err.to_string();
            Outcome::REFUSED
        }
    }
}

/// The real scene files the scene target damages.
pub struct SceneCorpus {
    files: Vec<(PathBuf, String)>,
}

impl SceneCorpus {
    /// Every `*.toml` directly under `sim-scenes/` (`mate_scene::scene_dir`), by name.
    pub fn load() -> Self {
        let mut files: Vec<(PathBuf, String)> = std::fs::read_dir(mate_scene::scene_dir())
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .filter_map(|p| std::fs::read_to_string(&p).ok().map(|t| (p, t)))
            .collect();
        files.sort();
        Self { files }
    }

    /// Scene files in the corpus.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// Whether the corpus has no file (no `sim-scenes/` found).
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }

    /// The text of an input and the path it is parsed as.
    pub fn text(&self, input: &SceneInput) -> (String, PathBuf) {
        match input {
            SceneInput::Text(text) => (text.clone(), PathBuf::from("fuzz.toml")),
            SceneInput::Damaged(_, _) if self.files.is_empty() => {
                (String::new(), PathBuf::from("fuzz.toml"))
            }
            SceneInput::Damaged(file, damage) => {
                let (path, text) = &self.files[file % self.files.len()];
                let mut text = text.clone();
                for d in damage {
                    apply(&mut text, d);
                }
                (text, path.clone())
            }
        }
    }

    /// Parses and validates an input as a scene file; one that validates is described and
    /// hashed, and must hold no non-finite number.
    pub fn check(&self, input: &SceneInput) -> Outcome {
        let (text, path) = self.text(input);
        match mate_scene::Scene::from_toml_str(&text, Path::new(&path)) {
            Ok(scene) => {
                let _ = scene.describe().to_string();
                let _ = mate_scene::scene_sha256(&scene);
                Outcome {
                    accepted: true,
                    non_finite: non_finite_in(&format!("{scene:?}")),
                    violations: 0,
                }
            }
            Err(err) => {
                let _ = err.to_string();
                Outcome::REFUSED
            }
        }
    }
}

/// The char boundary at or before `fraction`/65536 of `text`.
fn at(text: &str, fraction: u16) -> usize {
    let mut i = text.len() * usize::from(fraction) / 65_536;
    while !text.is_char_boundary(i) {
        i -= 1;
    }
    i
}

fn line_around(text: &str, i: usize) -> (usize, usize) {
    let start = text[..i].rfind('\n').map_or(0, |p| p + 1);
    let end = text[i..].find('\n').map_or(text.len(), |p| i + p + 1);
    (start, end)
}

fn apply(text: &mut String, damage: &Damage) {
    match damage {
        Damage::Insert(p, piece) => {
            let i = at(text, *p);
            text.insert_str(i, piece);
        }
        Damage::Replace(p, piece) => {
            let i = at(text, *p);
            let word = |c: char| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '+' | '_');
            let start = text[..i]
                .char_indices()
                .rev()
                .find(|(_, c)| !word(*c))
                .map_or(0, |(p, c)| p + c.len_utf8());
            let end = text[i..]
                .find(|c: char| !word(c))
                .map_or(text.len(), |p| i + p);
            text.replace_range(start..end, piece);
        }
        Damage::DeleteLine(p) => {
            let (start, end) = line_around(text, at(text, *p));
            text.replace_range(start..end, "");
        }
        Damage::RepeatLine(p, n) => {
            let (start, end) = line_around(text, at(text, *p));
            let mut line = text[start..end].to_owned();
            if !line.ends_with('\n') {
                line.push('\n');
            }
            text.insert_str(end, &line.repeat(usize::from(*n)));
        }
        Damage::Cut(p) => {
            let i = at(text, *p);
            text.truncate(i);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_numbers_are_counted_and_words_are_not() {
        assert_eq!(non_finite_in("Vec3 { x: NaN, y: -inf, z: inf }"), 3);
        assert_eq!(non_finite_in("[1.0, NaN]"), 1);
        assert_eq!(non_finite_in("name: \"info\", s: \"inf\", k: \"NaN\""), 0);
        assert_eq!(non_finite_in("Infinite { x: 1.0 }"), 0);
        assert_eq!(non_finite_in("t: \"a inf b \\\" NaN \", v: [inf]"), 1);
    }

    #[test]
    fn damage_keeps_char_boundaries() {
        let mut t = "a = \"é\"\nb = 1.5\n".to_owned();
        for p in [0u16, 3, 7, 9, 30_000, 65_535] {
            let mut u = t.clone();
            apply(&mut u, &Damage::Replace(p, "nan"));
            apply(&mut u, &Damage::Cut(p));
            apply(&mut u, &Damage::RepeatLine(p, 3));
            apply(&mut u, &Damage::DeleteLine(p));
            apply(&mut u, &Damage::Insert(p, "["));
        }
        apply(&mut t, &Damage::Replace(60_000, "inf"));
        assert!(t.contains("inf"), "{t}");
    }
}
