//! The written URDF loads, unchanged, in two third-party readers: ROS's `urdf_parser_py` and
//! MuJoCo's URDF compiler (`tests/python/check_urdf.py`, their packages in
//! `tests/python/requirements.txt`). Link and joint counts, every joint's limits and the total
//! mass must be what the robot file says (MuJoCo welds the URDF root to the world and fuses it
//! there, so it counts the mass of the moving bodies: all but the base link).

use std::path::PathBuf;
use std::process::Command;

use mate_kinematics::RobotModel;

#[test]
fn g1_urdf_loads_in_urdf_parser_py_and_mujoco() {
    let model = RobotModel::builtin_g1().expect("G1 loads");
    let dir = std::env::temp_dir().join(format!("mate-urdf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let urdf = dir.join("g1.urdf");
    std::fs::write(&urdf, mate_urdf::to_urdf(&model)).unwrap();
    let revolute: Vec<String> = model
        .joints()
        .iter()
        .map(|j| {
            format!(
                "{{\"name\":\"{}\",\"lower\":{:?},\"upper\":{:?},\"effort\":{:?},\"velocity\":{:?}}}",
                j.name, j.lower_rad, j.upper_rad, j.effort_n_m, j.velocity_rad_per_sec
            )
        })
        .collect();
    let expect = format!(
        "{{\"links\":{},\"fixed\":{},\"mass_kg\":{:?},\"root_mass_kg\":{:?},\"revolute\":[{}]}}",
        model.links().len() + model.frames().len(),
        model.frames().len(),
        model.total_mass_kg(),
        model.links()[model.base_link()].mass_kg,
        revolute.join(",")
    );
    let expect_path = dir.join("expect.json");
    std::fs::write(&expect_path, expect).unwrap();
    let script =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../tests/python/check_urdf.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(&urdf)
        .arg(&expect_path)
        .output()
        .expect("python3 runs (tests/python/requirements.txt has mujoco and urdf_parser_py)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stdout}");
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        out.status.success(),
        "third-party URDF readers disagree with the robot file:\n{stdout}\n{stderr}"
    );
}
