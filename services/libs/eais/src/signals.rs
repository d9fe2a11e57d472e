//! The per-frame input signals of spec §1 and their validation.

use crate::EaisError;
use crate::numeric::unwrap_angles;

/// One robot's per-frame signals of one episode (spec §1). Row-major, one row per frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RobotSignals {
    /// Base position x, y, z (m) and base yaw (rad) per frame. Pass the raw yaw as recorded,
    /// in (-pi, pi]: the library unwraps it over the episode (spec §1) with numpy's `unwrap`
    /// rule (a step larger than pi in magnitude is shifted by a multiple of 2 pi).
    pub base: Vec<[f64; 4]>,
    /// The 29 body joint positions (rad) per frame.
    pub body: Vec<[f64; 29]>,
    /// The 14 hand joint positions (rad) per frame, left hand then right.
    pub hands: Vec<[f64; 14]>,
    /// `contact_i(t)`: whether a hand or wrist link touches a non-robot entity (spec §1).
    pub contact: Vec<bool>,
}

/// One joint episode's signals.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EpisodeSignals {
    /// The episode id written into the manifest.
    pub episode_id: String,
    /// Every robot of the episode, in the order of the manifest's `robot` index.
    pub robots: Vec<RobotSignals>,
    /// The scene group: frames × n_scene variables (may be 0 variables), each free object's
    /// x, y, z and each articulated joint in the scene file's order (spec §1). An empty vector
    /// is accepted as "no scene variable"; otherwise it has one row per frame.
    pub scene: Vec<Vec<f64>>,
}

impl EpisodeSignals {
    /// The episode's frame count `T`: the first robot's base rows, or the scene rows when the
    /// episode has no robot.
    pub fn frames(&self) -> usize {
        match self.robots.first() {
            Some(robot) => robot.base.len(),
            None => self.scene.len(),
        }
    }

    /// The number of scene variables (0 when the scene group is empty).
    pub fn scene_width(&self) -> usize {
        self.scene.first().map_or(0, Vec::len)
    }

    /// Checks the spec §1 shape: every signal has `T >= 1` frames, the scene rows have one
    /// width, every value is finite.
    pub fn validate(&self) -> Result<(), EaisError> {
        let episode = || self.episode_id.clone();
        let frames = self.frames();
        if frames == 0 {
            return Err(EaisError::EmptyEpisode { episode: episode() });
        }
        let check_len = |signal: String, found: usize| {
            if found == frames {
                Ok(())
            } else {
                Err(EaisError::FrameCountMismatch {
                    episode: episode(),
                    signal,
                    expected: frames,
                    found,
                })
            }
        };
        for (i, robot) in self.robots.iter().enumerate() {
            check_len(format!("robot {i} base"), robot.base.len())?;
            check_len(format!("robot {i} body"), robot.body.len())?;
            check_len(format!("robot {i} hands"), robot.hands.len())?;
            check_len(format!("robot {i} contact"), robot.contact.len())?;
            check_finite(&episode, &format!("robot {i} base"), robot.base.iter())?;
            check_finite(&episode, &format!("robot {i} body"), robot.body.iter())?;
            check_finite(&episode, &format!("robot {i} hands"), robot.hands.iter())?;
        }
        if !self.scene.is_empty() {
            check_len("scene".to_owned(), self.scene.len())?;
            let width = self.scene_width();
            for (frame, row) in self.scene.iter().enumerate() {
                if row.len() != width {
                    return Err(EaisError::SceneWidthMismatch {
                        episode: episode(),
                        frame,
                        expected: width,
                        found: row.len(),
                    });
                }
            }
            check_finite(&episode, "scene", self.scene.iter())?;
        }
        Ok(())
    }
}

fn check_finite<'a, R: AsRef<[f64]> + 'a>(
    episode: &dyn Fn() -> String,
    signal: &str,
    rows: impl Iterator<Item = &'a R>,
) -> Result<(), EaisError> {
    for (frame, row) in rows.enumerate() {
        for (variable, &value) in row.as_ref().iter().enumerate() {
            if !value.is_finite() {
                return Err(EaisError::NonFinite {
                    episode: episode(),
                    signal: signal.to_owned(),
                    frame,
                    variable,
                    value,
                });
            }
        }
    }
    Ok(())
}

/// The four state groups of spec §1, in the tie order of spec §2 and §6.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Group {
    Base = 0,
    Body = 1,
    Hands = 2,
    Scene = 3,
}

impl Group {
    pub(crate) const ROBOT: [Group; 3] = [Group::Base, Group::Body, Group::Hands];
}

/// A row-major frames × width matrix of one group's variables.
#[derive(Debug, Clone, Copy)]
pub(crate) struct GroupData<'a> {
    pub(crate) x: &'a [f64],
    pub(crate) width: usize,
}

impl<'a> GroupData<'a> {
    /// The variables of frame `t`.
    #[inline]
    pub(crate) fn row(&self, t: usize) -> &'a [f64] {
        &self.x[t * self.width..(t + 1) * self.width]
    }
}

/// A validated episode in the layout the computation reads: flat row-major groups, the base yaw
/// unwrapped (spec §1).
pub(crate) struct Prepared<'a> {
    pub(crate) frames: usize,
    pub(crate) signals: &'a EpisodeSignals,
    /// Per robot: the base group with the yaw unwrapped, flat.
    base: Vec<Vec<f64>>,
    scene: Vec<f64>,
    scene_width: usize,
}

impl<'a> Prepared<'a> {
    pub(crate) fn new(signals: &'a EpisodeSignals) -> Result<Self, EaisError> {
        signals.validate()?;
        let frames = signals.frames();
        let mut yaw = Vec::with_capacity(frames);
        let base = signals
            .robots
            .iter()
            .map(|robot| {
                yaw.clear();
                yaw.extend(robot.base.iter().map(|row| row[3]));
                unwrap_angles(&mut yaw);
                let mut flat = Vec::with_capacity(frames * 4);
                for (row, &unwrapped) in robot.base.iter().zip(&yaw) {
                    flat.extend_from_slice(&[row[0], row[1], row[2], unwrapped]);
                }
                flat
            })
            .collect();
        let scene_width = signals.scene_width();
        let mut scene = Vec::with_capacity(frames * scene_width);
        if scene_width > 0 {
            for row in &signals.scene {
                scene.extend_from_slice(row);
            }
        }
        Ok(Prepared {
            frames,
            signals,
            base,
            scene,
            scene_width,
        })
    }

    pub(crate) fn robots(&self) -> usize {
        self.signals.robots.len()
    }

    /// Group `g` of robot `robot` (the scene group is the same for every robot).
    pub(crate) fn group(&self, robot: usize, g: Group) -> GroupData<'_> {
        match g {
            Group::Base => GroupData {
                x: &self.base[robot],
                width: 4,
            },
            Group::Body => GroupData {
                x: self.signals.robots[robot].body.as_flattened(),
                width: 29,
            },
            Group::Hands => GroupData {
                x: self.signals.robots[robot].hands.as_flattened(),
                width: 14,
            },
            Group::Scene => self.scene(),
        }
    }

    /// The scene group; with 0 variables its width is 0.
    pub(crate) fn scene(&self) -> GroupData<'_> {
        GroupData {
            x: &self.scene,
            width: self.scene_width,
        }
    }

    pub(crate) fn contact(&self, robot: usize) -> &[bool] {
        &self.signals.robots[robot].contact
    }
}
