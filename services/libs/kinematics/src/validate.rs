//! Turns a parsed [`RobotFile`] into a [`RobotModel`], checking everything the kinematics and
//! the physics rely on. Each check returns the first problem found as a [`ModelError`].
//!
//! The file format itself (`mate_scene::robot`) only parses. The checks stay here, with the
//! model, because each one guards the value being built from it (a link index, a normalised
//! axis, an inertia computed from a shape, the joint tree): checking the file in a second,
//! separate walk would duplicate every rule.

use std::collections::{HashMap, HashSet, VecDeque};

use nalgebra::{Unit, Vector3};

use crate::layout::{BODY_JOINTS, HAND_JOINTS};
use crate::model::{
    Camera, Collision, Frame, FrameId, Joint, JointSlot, Link, ModelError, REQUIRED_FRAMES,
    RobotModel, TaskFrames, inertia_in_link, isometry, isometry_from, layout_slots, shape_of,
};
use mate_scene::robot::{Layout, PoseSpec, RobotFile};

fn finite(what: impl FnOnce() -> String, values: &[f64]) -> Result<(), ModelError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(ModelError::NonFinite(what()))
    }
}

fn finite_pose(what: impl FnOnce() -> String, pose: &PoseSpec) -> Result<(), ModelError> {
    let mut all = pose.xyz_m.to_vec();
    all.extend_from_slice(&pose.rpy_rad);
    finite(what, &all)
}

fn build_links(file: &RobotFile) -> Result<Vec<Link>, ModelError> {
    let mut seen = HashSet::new();
    let mut links = Vec::with_capacity(file.links.len());
    for spec in &file.links {
        if !seen.insert(spec.name.as_str()) {
            return Err(ModelError::DuplicateName {
                kind: "link",
                name: spec.name.clone(),
            });
        }
        finite(|| format!("link {}", spec.name), &[spec.mass_kg])?;
        finite(|| format!("link {} com_m", spec.name), &spec.com_m)?;
        if spec.mass_kg <= 0.0 {
            return Err(ModelError::NonPositiveMass {
                link: spec.name.clone(),
                mass_kg: spec.mass_kg,
            });
        }
        let mut collisions = Vec::with_capacity(spec.collisions.len());
        for c in &spec.collisions {
            let pose = PoseSpec {
                xyz_m: c.xyz_m,
                rpy_rad: c.rpy_rad,
            };
            finite_pose(|| format!("link {} collision pose", spec.name), &pose)?;
            collisions.push(Collision {
                shape: shape_of(&spec.name, c)?,
                link_from_shape: isometry_from(c.xyz_m, c.rpy_rad),
            });
        }
        let inertia = match (spec.inertia_diag_kg_m2, collisions.first()) {
            (Some(i), _) => {
                finite(|| format!("link {} inertia", spec.name), &i)?;
                Vector3::new(i[0], i[1], i[2])
            }
            (None, Some(first)) => inertia_in_link(first, spec.mass_kg),
            (None, None) => return Err(ModelError::BadInertia(spec.name.clone())),
        };
        // Principal moments must be positive and satisfy the triangle inequality.
        let (a, b, c) = (inertia.x, inertia.y, inertia.z);
        let slack = 1e-12;
        if a <= 0.0
            || b <= 0.0
            || c <= 0.0
            || a + b + slack < c
            || a + c + slack < b
            || b + c + slack < a
        {
            return Err(ModelError::BadInertia(spec.name.clone()));
        }
        links.push(Link {
            name: spec.name.clone(),
            mass_kg: spec.mass_kg,
            com_m: Vector3::new(spec.com_m[0], spec.com_m[1], spec.com_m[2]),
            inertia_diag_kg_m2: inertia,
            collisions,
        });
    }
    Ok(links)
}

/// Joints in file order, with link indices resolved.
fn build_joints(
    file: &RobotFile,
    link_index: &HashMap<&str, usize>,
) -> Result<Vec<Joint>, ModelError> {
    let Layout::G1Dof29Dex3 = file.robot.layout;
    let expected = BODY_JOINTS + HAND_JOINTS;
    if file.joints.len() != expected {
        return Err(ModelError::WrongJointCount {
            layout: file.robot.layout,
            expected,
            found: file.joints.len(),
        });
    }
    let slots = layout_slots();
    let mut seen = HashSet::new();
    let mut joints = Vec::with_capacity(expected);
    for spec in &file.joints {
        let name = &spec.name;
        if !seen.insert(name.as_str()) {
            return Err(ModelError::DuplicateName {
                kind: "joint",
                name: name.clone(),
            });
        }
        let slot = *slots
            .get(name.as_str())
            .ok_or_else(|| ModelError::UnknownJoint(name.clone()))?;
        let find = |link: &str, role| {
            link_index
                .get(link)
                .copied()
                .ok_or_else(|| ModelError::UnknownLink {
                    owner: format!("joint {name:?}"),
                    role,
                    link: link.to_string(),
                })
        };
        let parent_link = find(&spec.parent, "parent")?;
        let child_link = find(&spec.child, "child")?;
        finite_pose(|| format!("joint {name} origin"), &spec.origin)?;
        finite(|| format!("joint {name} axis"), &spec.axis)?;
        let l = &spec.limits;
        let p = &spec.pd_hint;
        finite(
            || format!("joint {name} limits, default or gains"),
            &[
                l.lower_rad,
                l.upper_rad,
                l.velocity_rad_per_sec,
                l.effort_n_m,
                spec.default_rad,
                p.kp_n_m_per_rad,
                p.kd_n_m_s_per_rad,
            ],
        )?;
        if l.lower_rad > l.upper_rad {
            return Err(ModelError::LimitsInverted {
                joint: name.clone(),
                lower_rad: l.lower_rad,
                upper_rad: l.upper_rad,
            });
        }
        if spec.default_rad < l.lower_rad || spec.default_rad > l.upper_rad {
            return Err(ModelError::DefaultOutsideLimits(name.clone()));
        }
        if let Some(closed) = spec.closed_rad
            && !(l.lower_rad..=l.upper_rad).contains(&closed)
        {
            return Err(ModelError::ClosedOutsideLimits(name.clone()));
        }
        let non_positive = |what| ModelError::NonPositiveLimit {
            joint: name.clone(),
            what,
        };
        if l.velocity_rad_per_sec <= 0.0 {
            return Err(non_positive("velocity limit"));
        }
        if l.effort_n_m <= 0.0 {
            return Err(non_positive("effort limit"));
        }
        if p.kp_n_m_per_rad < 0.0 {
            return Err(non_positive("kp"));
        }
        if p.kd_n_m_s_per_rad < 0.0 {
            return Err(non_positive("kd"));
        }
        // Guarded normalisation: a zero axis is an error value, never a NaN axis.
        let axis = Unit::try_new(Vector3::new(spec.axis[0], spec.axis[1], spec.axis[2]), 1e-9)
            .ok_or_else(|| ModelError::ZeroAxis(name.clone()))?;
        joints.push(Joint {
            name: name.clone(),
            parent_link,
            child_link,
            parent_from_joint: isometry(&spec.origin),
            axis,
            lower_rad: l.lower_rad,
            upper_rad: l.upper_rad,
            velocity_rad_per_sec: l.velocity_rad_per_sec,
            effort_n_m: l.effort_n_m,
            default_rad: spec.default_rad,
            closed_rad: spec.closed_rad,
            kp_n_m_per_rad: p.kp_n_m_per_rad,
            kd_n_m_s_per_rad: p.kd_n_m_s_per_rad,
            slot,
        });
    }
    Ok(joints)
}

/// Orders joints parents-first by a breadth-first walk from the base; every link must be
/// reached exactly once.
fn topological(
    joints: Vec<Joint>,
    links: &[Link],
    base_link: usize,
) -> Result<Vec<Joint>, ModelError> {
    let mut parent_joint: Vec<Option<usize>> = vec![None; links.len()];
    for (j, joint) in joints.iter().enumerate() {
        if joint.child_link == base_link || parent_joint[joint.child_link].is_some() {
            return Err(ModelError::MultipleParents(
                links[joint.child_link].name.clone(),
            ));
        }
        parent_joint[joint.child_link] = Some(j);
    }
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); links.len()];
    for (j, joint) in joints.iter().enumerate() {
        children[joint.parent_link].push(j);
    }
    let mut order = Vec::with_capacity(joints.len());
    let mut reached = vec![false; links.len()];
    reached[base_link] = true;
    let mut queue = VecDeque::from([base_link]);
    while let Some(link) = queue.pop_front() {
        for &j in &children[link] {
            let child = joints[j].child_link;
            reached[child] = true;
            order.push(j);
            queue.push_back(child);
        }
    }
    if let Some(l) = reached.iter().position(|r| !r) {
        return Err(ModelError::Disconnected(links[l].name.clone()));
    }
    let mut slots: Vec<Option<Joint>> = joints.into_iter().map(Some).collect();
    Ok(order.into_iter().filter_map(|j| slots[j].take()).collect())
}

fn build_frames(
    file: &RobotFile,
    link_index: &HashMap<&str, usize>,
) -> Result<Vec<Frame>, ModelError> {
    let mut seen = HashSet::new();
    let mut frames = Vec::with_capacity(file.frames.len());
    for spec in &file.frames {
        if link_index.contains_key(spec.name.as_str()) || !seen.insert(spec.name.as_str()) {
            return Err(ModelError::DuplicateName {
                kind: "frame",
                name: spec.name.clone(),
            });
        }
        let link = link_index
            .get(spec.parent.as_str())
            .copied()
            .ok_or_else(|| ModelError::UnknownLink {
                owner: format!("frame {:?}", spec.name),
                role: "parent",
                link: spec.parent.clone(),
            })?;
        finite_pose(|| format!("frame {} origin", spec.name), &spec.origin)?;
        frames.push(Frame {
            name: spec.name.clone(),
            link,
            link_from_frame: isometry(&spec.origin),
        });
    }
    Ok(frames)
}

fn build_cameras(file: &RobotFile, frames: &[Frame]) -> Result<Vec<Camera>, ModelError> {
    let mut seen = HashSet::new();
    let mut cameras = Vec::with_capacity(file.cameras.len());
    for spec in &file.cameras {
        if !seen.insert(spec.name.as_str()) {
            return Err(ModelError::DuplicateName {
                kind: "camera",
                name: spec.name.clone(),
            });
        }
        let frame = frames
            .iter()
            .position(|f| f.name == spec.frame)
            .ok_or_else(|| ModelError::UnknownFrame {
                camera: spec.name.clone(),
                frame: spec.frame.clone(),
            })?;
        let (b, fov) = (spec.stereo_baseline_m, spec.horizontal_fov_rad);
        finite(|| format!("camera {}", spec.name), &[b, fov])?;
        if b <= 0.0 || fov <= 0.0 {
            return Err(ModelError::BadCamera(spec.name.clone()));
        }
        cameras.push(Camera {
            name: spec.name.clone(),
            frame,
            stereo_baseline_m: b,
            horizontal_fov_rad: fov,
        });
    }
    Ok(cameras)
}

/// Validates `file` and builds the indexed model.
pub(crate) fn build(file: &RobotFile) -> Result<RobotModel, ModelError> {
    let h = file.robot.standing_base_height_m;
    finite(|| "standing_base_height_m".to_string(), &[h])?;
    if h <= 0.0 {
        return Err(ModelError::BadStandingHeight);
    }
    let links = build_links(file)?;
    let link_index: HashMap<&str, usize> = links
        .iter()
        .enumerate()
        .map(|(i, l)| (l.name.as_str(), i))
        .collect();
    let base_link = link_index
        .get(file.robot.base_link.as_str())
        .copied()
        .ok_or_else(|| ModelError::UnknownLink {
            owner: "robot".to_string(),
            role: "base",
            link: file.robot.base_link.clone(),
        })?;
    let joints = topological(build_joints(file, &link_index)?, &links, base_link)?;
    let frames = build_frames(file, &link_index)?;
    let cameras = build_cameras(file, &frames)?;

    let mut body_joint = [0; BODY_JOINTS];
    let mut hand_joint = [0; HAND_JOINTS];
    let mut body_ancestors = vec![0u32; links.len()];
    for (j, joint) in joints.iter().enumerate() {
        let inherited = body_ancestors[joint.parent_link];
        body_ancestors[joint.child_link] = match joint.slot {
            JointSlot::Body(i) => {
                body_joint[i] = j;
                inherited | (1 << i)
            }
            JointSlot::Hand(i) => {
                hand_joint[i] = j;
                inherited
            }
        };
    }

    let required = |name: &'static str| {
        frames
            .iter()
            .position(|f| f.name == name)
            .map(FrameId::Frame)
            .ok_or(ModelError::MissingFrame(name))
    };
    let [
        head,
        left_wrist,
        right_wrist,
        left_palm,
        right_palm,
        head_camera,
    ] = REQUIRED_FRAMES;
    let task_frames = TaskFrames {
        head: required(head)?,
        left_wrist: required(left_wrist)?,
        right_wrist: required(right_wrist)?,
        left_palm: required(left_palm)?,
        right_palm: required(right_palm)?,
        head_camera: required(head_camera)?,
    };

    Ok(RobotModel {
        name: file.robot.name.clone(),
        base_link,
        standing_base_height_m: h,
        links,
        joints,
        frames,
        cameras,
        body_joint,
        hand_joint,
        body_ancestors,
        task_frames,
    })
}
