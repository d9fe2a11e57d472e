//! The dataset's columns: their LeRobot feature descriptions (`meta/info.json`), one Arrow
//! record batch per trajectory for the parquet files, and the per-feature statistics, all from
//! one list of [`Column`]s so that the three cannot disagree.

use crate::stats::Stats;
use crate::trajectory::{self, PARTNER_POSE_DIM, STATE43_DIM, Trajectory};
use arrow_array::{
    ArrayRef, BooleanArray, FixedSizeListArray, Float32Array, Int64Array, RecordBatch,
};
use arrow_schema::{DataType, Field, Schema};
use mate_proto::layout;
use std::collections::BTreeMap;
use std::sync::Arc;

/// The state column (46-D, `layout` order).
pub const STATE: &str = "observation.state";
/// The ψ0-style 43-D state column.
pub const STATE43: &str = "observation.state_psi0";
/// The action column (78-D, `layout` order).
pub const ACTION: &str = "action";
/// The partner-conditioned columns: never part of `observation.*`, so that no LeRobot policy
/// takes them as robot state by its key.
pub const OBJECTS: &str = "partner.object_positions";
/// Articulation positions (rad or m, scene order).
pub const ARTICULATIONS: &str = "partner.articulation_positions";
/// The partner's base pose (x, y, z, qw, qx, qy, qz) in the world frame.
pub const PARTNER_POSE: &str = "partner.base_pose";

/// Widths of the scene columns over a whole dataset: every trajectory is padded with zeros to
/// the widest (scenes differ in how many objects and articulations they declare).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SceneWidths {
    /// Object position values (3 per object).
    pub objects: usize,
    /// Articulation positions.
    pub articulations: usize,
}

impl SceneWidths {
    /// The widest over `trajectories`.
    pub fn of<'a>(trajectories: impl IntoIterator<Item = &'a Trajectory>) -> Self {
        let mut w = SceneWidths::default();
        for t in trajectories {
            for row in &t.objects {
                w.objects = w.objects.max(row.len());
            }
            for row in &t.articulations {
                w.articulations = w.articulations.max(row.len());
            }
        }
        w
    }
}

/// A LeRobot feature: dtype, shape and dimension names.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Feature {
    /// `float32`, `int64`, `bool`, `video`.
    pub dtype: &'static str,
    /// Shape (`[1]` for a scalar; `[height, width, channels]` for video).
    pub shape: Vec<usize>,
    /// Dimension names, or null.
    pub names: Option<serde_json::Value>,
    /// Video details (video features only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub info: Option<serde_json::Value>,
}

fn vector(width: usize, names: Option<Vec<String>>) -> Feature {
    Feature {
        dtype: "float32",
        shape: vec![width],
        names: names.map(|n| serde_json::json!(n)),
        info: None,
    }
}

fn scalar(dtype: &'static str) -> Feature {
    Feature {
        dtype,
        shape: vec![1],
        names: None,
        info: None,
    }
}

/// Which optional columns a dataset has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Scene widths.
    pub scene: SceneWidths,
    /// Whether the EAIS columns are present.
    pub eais: bool,
}

/// The non-video features in column order.
pub fn features(layout_: &Layout) -> Vec<(String, Feature)> {
    let mut out = vec![
        (
            STATE.into(),
            vector(layout::STATE_DIM, Some(trajectory::state_names())),
        ),
        (
            STATE43.into(),
            vector(
                STATE43_DIM,
                Some(trajectory::state_names()[..STATE43_DIM].to_vec()),
            ),
        ),
        (
            ACTION.into(),
            vector(layout::ACTION_DIM, Some(trajectory::action_names())),
        ),
        (
            OBJECTS.into(),
            vector(
                layout_.scene.objects,
                Some(
                    (0..layout_.scene.objects)
                        .map(|i| format!("object{}_{}", i / 3, ["x_m", "y_m", "z_m"][i % 3]))
                        .collect(),
                ),
            ),
        ),
        (
            ARTICULATIONS.into(),
            vector(
                layout_.scene.articulations,
                Some(
                    (0..layout_.scene.articulations)
                        .map(|i| format!("articulation{i}"))
                        .collect(),
                ),
            ),
        ),
        (
            PARTNER_POSE.into(),
            vector(
                PARTNER_POSE_DIM,
                Some(
                    ["x_m", "y_m", "z_m", "qw", "qx", "qy", "qz"]
                        .map(String::from)
                        .to_vec(),
                ),
            ),
        ),
        ("stage_index".into(), scalar("int64")),
        ("command_status".into(), scalar("int64")),
        ("next.done".into(), scalar("bool")),
    ];
    // A dataset whose scenes declare no object (or no articulation) has no such column: a
    // zero-width vector is no feature a loader can stack.
    out.retain(|(_, f)| f.shape != [0]);
    if layout_.eais {
        out.push(("eais.weight".into(), scalar("float32")));
        out.push(("eais.multiplicity".into(), scalar("int64")));
    }
    out.extend(
        ["timestamp"]
            .into_iter()
            .map(|k| (k.to_owned(), scalar("float32"))),
    );
    out.extend(
        ["frame_index", "episode_index", "index", "task_index"]
            .into_iter()
            .map(|k| (k.to_owned(), scalar("int64"))),
    );
    out
}

/// Where one trajectory sits in the dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Placement {
    /// Its episode index.
    pub episode_index: i64,
    /// Global index of its first frame.
    pub first_index: i64,
    /// Its task index.
    pub task_index: i64,
}

/// Per-frame EAIS values of one trajectory.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EaisColumns {
    /// `w_t` per frame (0 where the frame is no candidate start).
    pub weight: Vec<f32>,
    /// `m_t` per frame (0 where it is never drawn).
    pub multiplicity: Vec<i64>,
}

fn padded(rows: &[Vec<f32>], width: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(rows.len() * width);
    for r in rows {
        out.extend_from_slice(&r[..r.len().min(width)]);
        out.extend(std::iter::repeat_n(0.0, width.saturating_sub(r.len())));
    }
    out
}

fn fixed_list(values: Vec<f32>, width: usize) -> ArrayRef {
    let item = Arc::new(Field::new("item", DataType::Float32, true));
    Arc::new(FixedSizeListArray::new(
        item,
        width as i32,
        Arc::new(Float32Array::from(values)),
        None,
    ))
}

/// The Arrow schema of the data files.
pub fn schema(layout_: &Layout) -> Arc<Schema> {
    let fields: Vec<Field> = features(layout_)
        .into_iter()
        .map(|(key, f)| {
            let dt = match (f.dtype, f.shape.as_slice()) {
                ("float32", [1]) if key == "timestamp" || key == "eais.weight" => DataType::Float32,
                ("float32", [w]) => DataType::FixedSizeList(
                    Arc::new(Field::new("item", DataType::Float32, true)),
                    *w as i32,
                ),
                ("bool", _) => DataType::Boolean,
                _ => DataType::Int64,
            };
            Field::new(key, dt, false)
        })
        .collect();
    Arc::new(Schema::new(fields))
}

/// One trajectory's rows, with its statistics added to `stats` (feature → stats).
pub fn batch(
    t: &Trajectory,
    layout_: &Layout,
    place: Placement,
    eais: Option<&EaisColumns>,
    stats: &mut BTreeMap<String, Stats>,
) -> Result<RecordBatch, arrow_schema::ArrowError> {
    let n = t.len();
    let period_secs = t.period_nanos as f64 / 1e9;
    let flat = |rows: &[[f32; layout::STATE_DIM]], width: usize| -> Vec<f32> {
        rows.iter()
            .flat_map(|r| r[..width].iter().copied())
            .collect()
    };
    let state = flat(&t.state, layout::STATE_DIM);
    let state43 = flat(&t.state, STATE43_DIM);
    let action: Vec<f32> = t.action.iter().flat_map(|r| r.iter().copied()).collect();
    let objects = padded(&t.objects, layout_.scene.objects);
    let articulations = padded(&t.articulations, layout_.scene.articulations);
    let pose: Vec<f32> = t
        .partner_pose
        .iter()
        .flat_map(|r| r.iter().copied())
        .collect();
    let timestamp: Vec<f32> = (0..n).map(|i| (i as f64 * period_secs) as f32).collect();
    let frame_index: Vec<i64> = (0..n as i64).collect();
    let index: Vec<i64> = (0..n as i64).map(|i| place.first_index + i).collect();
    let done: Vec<bool> = (0..n).map(|i| i + 1 == n).collect();
    let mut add = |key: &str, values: &[f32], width: usize| {
        stats
            .entry(key.to_owned())
            .or_insert_with(|| Stats::new(width))
            .add_rows(values, width);
    };
    add(STATE, &state, layout::STATE_DIM);
    add(STATE43, &state43, STATE43_DIM);
    add(ACTION, &action, layout::ACTION_DIM);
    add(OBJECTS, &objects, layout_.scene.objects);
    add(ARTICULATIONS, &articulations, layout_.scene.articulations);
    add(PARTNER_POSE, &pose, PARTNER_POSE_DIM);
    add("timestamp", &timestamp, 1);
    let as_f32 = |v: &[i64]| v.iter().map(|x| *x as f32).collect::<Vec<_>>();
    add("stage_index", &as_f32(&t.stage), 1);
    add("command_status", &as_f32(&t.command_status), 1);
    add("frame_index", &as_f32(&frame_index), 1);
    add("index", &as_f32(&index), 1);
    add("episode_index", &vec![place.episode_index as f32; n], 1);
    add("task_index", &vec![place.task_index as f32; n], 1);
    add(
        "next.done",
        &done
            .iter()
            .map(|d| f32::from(u8::from(*d)))
            .collect::<Vec<_>>(),
        1,
    );
    let mut columns: BTreeMap<&str, ArrayRef> = BTreeMap::new();
    columns.insert(STATE, fixed_list(state, layout::STATE_DIM));
    columns.insert(STATE43, fixed_list(state43, STATE43_DIM));
    columns.insert(ACTION, fixed_list(action, layout::ACTION_DIM));
    columns.insert(OBJECTS, fixed_list(objects, layout_.scene.objects));
    columns.insert(
        ARTICULATIONS,
        fixed_list(articulations, layout_.scene.articulations),
    );
    columns.insert(PARTNER_POSE, fixed_list(pose, PARTNER_POSE_DIM));
    columns.insert("stage_index", Arc::new(Int64Array::from(t.stage.clone())));
    columns.insert(
        "command_status",
        Arc::new(Int64Array::from(t.command_status.clone())),
    );
    columns.insert("next.done", Arc::new(BooleanArray::from(done)));
    if layout_.eais {
        let empty = EaisColumns {
            weight: vec![0.0; n],
            multiplicity: vec![0; n],
        };
        let e = eais.unwrap_or(&empty);
        add("eais.weight", &e.weight, 1);
        add("eais.multiplicity", &as_f32(&e.multiplicity), 1);
        columns.insert(
            "eais.weight",
            Arc::new(Float32Array::from(e.weight.clone())),
        );
        columns.insert(
            "eais.multiplicity",
            Arc::new(Int64Array::from(e.multiplicity.clone())),
        );
    }
    columns.insert("timestamp", Arc::new(Float32Array::from(timestamp)));
    columns.insert("frame_index", Arc::new(Int64Array::from(frame_index)));
    columns.insert(
        "episode_index",
        Arc::new(Int64Array::from(vec![place.episode_index; n])),
    );
    columns.insert("index", Arc::new(Int64Array::from(index)));
    columns.insert(
        "task_index",
        Arc::new(Int64Array::from(vec![place.task_index; n])),
    );
    let ordered: Vec<ArrayRef> = features(layout_)
        .iter()
        .filter_map(|(key, _)| columns.remove(key.as_str()))
        .collect();
    stats.retain(|key, _| columns_kept(layout_, key));
    RecordBatch::try_new(schema(layout_), ordered)
}

fn columns_kept(layout_: &Layout, key: &str) -> bool {
    !((key == OBJECTS && layout_.scene.objects == 0)
        || (key == ARTICULATIONS && layout_.scene.articulations == 0))
}
