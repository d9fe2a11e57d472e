"""Datasets written by mate-export load unchanged in the real LeRobot (PyPI `lerobot[dataset]`).

Writes fixture episodes (`mate-export`'s `fixture` example: bottle-handoff, one episode in two
resumed files, one with a missing tick) and exports them with the `export` example into LeRobot
v3.0 and v2.1 (v2.1 then converted by LeRobot's own `convert_dataset_v21_to_v30`). Checks against
the recording decoded here with third-party readers (mcap + mcap-protobuf-support):

- every frame's `observation.state` / `action` equals the recording's values (as float32):
  frame t = tick t's state, action = the command applied at tick t + 1;
- slicing state/action by GR00T's `meta/modality.json` gives the named joint groups;
- per episode and per video key the MP4 frames equal the parquet rows, and the first and last
  frame of every episode decode through `LeRobotDataset.__getitem__`;
- `python/mate_sampler.py` draws starts by the EAIS multiplicities and uniformly;
- a v3.0 dataset written in two runs (`--append`) loads and checks as one;
- an ACT trained on the export by LeRobot's own `lerobot-train` (CPU, 20 steps) drives the
  focal robot of a lockstep `mate eval` trial through `python/mate_client/examples/
  lerobot_policy.py`: every tick applies a fresh command of the policy's (the `mate` binary:
  `MATE_BIN`, else `<target>/debug/mate`).

Run: `MATE_EXPORT_EXAMPLES=<target>/debug/examples python -m pytest tests/python/test_lerobot_export.py`
(the examples built by `cargo build -p mate-export --examples`).
"""

import dataclasses
import json
import os
import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import av  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap_protobuf.decoder import DecoderFactory  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "python"))

import mate_sampler  # noqa: E402

TICKS = 60
CAMERAS = """
[[camera]]
name = "ego"
stereo = { width_px = 96, height_px = 64, horizontal_fov_rad = 1.2, baseline_m = 0.06 }
"""


def built(env: str, name: str) -> Path:
    """A build output: `$env` when set, else `name` under the debug profile's target dir."""
    if os.environ.get(env):
        return Path(os.environ[env])
    return Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target")) / "debug" / name


def examples_dir() -> Path:
    return built("MATE_EXPORT_EXAMPLES", "examples")


def run(*args):
    out = subprocess.run([str(a) for a in args], capture_output=True, text=True)
    assert out.returncode == 0, f"{args}: {out.stderr}"
    return out.stdout


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    root = tmp_path_factory.mktemp("export")
    episodes = root / "episodes"
    run(examples_dir() / "fixture", episodes, TICKS)
    (root / "cameras.toml").write_text(CAMERAS)
    return root


def export(work: Path, fmt: str) -> tuple[Path, dict]:
    out = work / f"dataset-{fmt}"
    summary = json.loads(
        run(
            examples_dir() / "export", work / "episodes", "-o", out, "--format", fmt,
            "--robots", "all", "--cameras", work / "cameras.toml", "--json", "--overwrite",
        )
    )
    return out, summary


def recorded(files):
    """(episode id, robot) -> tick -> RobotState, the first file's copy of a tick kept."""
    states = defaultdict(dict)
    for path in sorted(files):
        episode = path.name.split(".")[0]
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for schema, _channel, _message, decoded in reader.iter_decoded_messages():
                if schema.name == "mate.v1.RobotState":
                    states[(episode, decoded.robot_index)].setdefault(decoded.tick, decoded)
    return states


def state46(s):
    g = s.projected_gravity
    return np.array(list(s.body_joint_position_rad) + list(s.hand_joint_position_rad) + [g.x, g.y, g.z], dtype=np.float32)


def action78(s):
    c = s.applied_command
    return np.array(
        [c.base_vx_mps, c.base_vy_mps, c.base_yaw_rate_radps, c.base_height_m, c.torso_roll_rad, c.torso_pitch_rad]
        + list(c.body_joint_target_rad) + list(c.body_joint_velocity_radps) + list(c.hand_joint_target_rad),
        dtype=np.float32,
    )


GROUPS_STATE = {
    "left_leg": lambda s: s.body_joint_position_rad[0:6],
    "right_leg": lambda s: s.body_joint_position_rad[6:12],
    "waist": lambda s: s.body_joint_position_rad[12:15],
    "left_arm": lambda s: s.body_joint_position_rad[15:22],
    "right_arm": lambda s: s.body_joint_position_rad[22:29],
    "left_hand": lambda s: s.hand_joint_position_rad[0:7],
    "right_hand": lambda s: s.hand_joint_position_rad[7:14],
    "projected_gravity": lambda s: [s.projected_gravity.x, s.projected_gravity.y, s.projected_gravity.z],
}
GROUPS_ACTION = {
    "body_command": lambda s: action78(s)[:64],
    "left_hand": lambda s: s.applied_command.hand_joint_target_rad[0:7],
    "right_hand": lambda s: s.applied_command.hand_joint_target_rad[7:14],
}


def check_dataset(root: Path, summary: dict, work: Path, modality_root: Path | None = None):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("mate/export-test", root=root)
    assert ds.meta.total_episodes == len(summary["episodes"]) == 4
    assert len(ds) == summary["frames"]
    rec = recorded((work / "episodes").glob("*.mcap"))
    # LeRobot's converter carries only its own files: GR00T's modality.json stays in the export.
    modality = json.loads(((modality_root or root) / "meta" / "modality.json").read_text())
    hf = ds.hf_dataset.with_format(None)
    by_episode = {e["episode_index"]: e for e in summary["episodes"]}
    state_col = np.asarray(hf["observation.state"], dtype=np.float32)
    action_col = np.asarray(hf["action"], dtype=np.float32)
    for i in range(len(hf)):
        row = hf[i]
        e = by_episode[row["episode_index"]]
        t = row["frame_index"]
        states = rec[(e["episode_id"], e["robot"])]
        np.testing.assert_array_equal(state_col[i], state46(states[t]), err_msg=f"state of row {i}")
        np.testing.assert_array_equal(action_col[i], action78(states[t + 1]), err_msg=f"action of row {i}")
        for name, group in GROUPS_STATE.items():
            sl = modality["state"][name]
            np.testing.assert_array_equal(state_col[i][sl["start"]:sl["end"]], np.asarray(group(states[t]), dtype=np.float32))
        for name, group in GROUPS_ACTION.items():
            sl = modality["action"][name]
            np.testing.assert_array_equal(action_col[i][sl["start"]:sl["end"]], np.asarray(group(states[t + 1]), dtype=np.float32))
    keys = ds.meta.video_keys
    assert keys == ["observation.images.ego_left", "observation.images.ego_right"]
    # Frames per video file equal the parquet rows of the episodes it holds.
    for key in keys:
        per_file = defaultdict(int)
        for ep in range(ds.meta.total_episodes):
            per_file[ds.meta.get_video_file_path(ep, key)] += by_episode[ep]["frames"]
        for rel, rows in per_file.items():
            with av.open(str(root / rel)) as container:
                frames = sum(1 for _ in container.decode(video=0))
            assert frames == rows, f"{rel}: {frames} frames, {rows} rows"
    # The first and last frame of every episode decode through LeRobot.
    start = 0
    for ep in range(ds.meta.total_episodes):
        n = by_episode[ep]["frames"]
        for i in (start, start + n - 1):
            item = ds[i]
            for key in keys:
                img = item[key]
                assert tuple(img.shape) == (3, 64, 96), (key, img.shape)
                assert float(img.float().mean()) > 0.0
        start += n
    return ds


def test_v3_export_loads_in_lerobot(work):
    root, summary = export(work, "lerobot-v3")
    assert [s["episode"] for s in summary["skipped"]] == ["ep-gap"]
    check_dataset(root, summary, work)


def test_appended_v3_export_loads_in_lerobot(work):
    out = work / "dataset-appended"
    shutil.rmtree(out, ignore_errors=True)
    episodes = work / "episodes"
    common = ["--format", "lerobot-v3", "--robots", "all", "--cameras", work / "cameras.toml", "--json"]
    first = json.loads(run(examples_dir() / "export", episodes / "ep-a.mcap", "-o", out, *common))
    second = json.loads(
        run(
            examples_dir() / "export", episodes / "ep-b.mcap", episodes / "ep-b.r1.mcap",
            episodes / "ep-gap.mcap", episodes / "ep-a.mcap", "-o", out, "--append", *common,
        )
    )
    assert second["appended_to"] == 2
    assert sorted(s["episode"] for s in second["skipped"]) == ["ep-a", "ep-gap"]
    merged = {"episodes": first["episodes"] + second["episodes"], "frames": first["frames"] + second["frames"]}
    check_dataset(out, merged, work)
    train = mate_sampler.split_episodes(out, "train") + mate_sampler.split_episodes(out, "val") + mate_sampler.split_episodes(out, "test")
    assert sorted(train) == list(range(4))


def test_v21_export_converts_and_loads_in_lerobot(work):
    from lerobot.scripts.convert_dataset_v21_to_v30 import convert_dataset

    root, summary = export(work, "lerobot-v2.1")
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v2.1"
    for e in summary["episodes"]:
        ep = e["episode_index"]
        table = pq.read_table(root / f"data/chunk-000/episode_{ep:06d}.parquet")
        assert table.num_rows == e["frames"]
        for key in summary["video_keys"]:
            with av.open(str(root / f"videos/chunk-000/{key}/episode_{ep:06d}.mp4")) as c:
                assert sum(1 for _ in c.decode(video=0)) == e["frames"]
    converted = work / "converted-v21"
    shutil.rmtree(converted, ignore_errors=True)
    shutil.copytree(root, converted)
    convert_dataset("mate/export-test", root=converted, push_to_hub=False)
    check_dataset(converted, summary, work, modality_root=root)


def test_sampler_draws_by_eais_multiplicities(work):
    root, summary = export(work, "lerobot-v3")
    plan = mate_sampler.load_plan(root)
    total = summary["frames"]
    eais = mate_sampler.EaisWindowSampler(root, mode="eais", seed=1)
    want = sum(m for e in plan["episodes"] for _i, m, _w in e["windows"])
    assert len(eais) == want
    drawn = list(eais)
    assert sorted(drawn) == sorted(mate_sampler.plan_starts(plan, "eais"))
    assert all(0 <= i < total for i in drawn)
    for e in plan["episodes"]:
        for index, _m, _w in e["windows"]:
            assert e["dataset_from_index"] <= index <= e["dataset_from_index"] + e["length"] - plan["params"]["H"]
    assert list(mate_sampler.EaisWindowSampler(root, seed=1)) == drawn
    uniform = mate_sampler.EaisWindowSampler(root, mode="uniform")
    assert len(uniform) == sum(m for e in plan["episodes"] for _i, m, _w in e["uniform_windows"])
    train = mate_sampler.split_episodes(root, "train")
    only = mate_sampler.EaisWindowSampler(root, episodes=train[:1])
    first = next(e for e in plan["episodes"] if e["episode_index"] == train[0])
    assert all(first["dataset_from_index"] <= i < first["dataset_from_index"] + first["length"] for i in only)
    with pytest.raises(ValueError):
        mate_sampler.EaisWindowSampler(root, mode="nope")


def mate_binary() -> Path:
    return built("MATE_BIN", "mate")


def test_act_trained_by_lerobot_drives_a_robot_through_the_wrapper(work):
    """LeRobot's own trainer (`lerobot-train`, ACT, CPU) on a `mate export` dataset, its
    checkpoint served by `python/mate_client/examples/lerobot_policy.py` (the saved pre- and
    post-processors around `select_action`) to the focal robot of a lockstep `mate eval` trial
    with camera frames: the trial runs out of ticks, so every one of its observations was
    answered by an action the gateway accepted (a rejected or missing answer ends a lockstep
    trial as "policy timeout")."""
    root, _summary = export(work, "lerobot-v3")
    train = work / "act-train"
    shutil.rmtree(train, ignore_errors=True)
    steps = 20
    trained = subprocess.run(
        [
            str(Path(sys.executable).parent / "lerobot-train"),
            "--dataset.repo_id=mate/export-test", f"--dataset.root={root}",
            "--policy.type=act", "--policy.device=cpu", "--policy.push_to_hub=false",
            "--policy.pretrained_backbone_weights=null", "--policy.dim_model=64",
            "--policy.dim_feedforward=128", "--policy.n_heads=2", "--policy.n_encoder_layers=1",
            "--policy.n_decoder_layers=1", "--policy.latent_dim=8", "--policy.chunk_size=10",
            "--policy.n_action_steps=10", f"--steps={steps}", "--batch_size=4", "--num_workers=0",
            f"--save_freq={steps}", "--log_freq=5", f"--output_dir={train}",
        ],
        capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
    assert trained.returncode == 0, trained.stderr[-4000:]
    checkpoint = train / "checkpoints" / "last" / "pretrained_model"
    assert (checkpoint / "model.safetensors").is_file(), sorted(p.name for p in train.rglob("*"))

    # The wrapper itself on one observation: a finite 78-D action from LeRobot's pipeline.
    sys.path.insert(0, str(REPO / "python" / "mate_client" / "examples"))
    from lerobot_policy import LeRobotPolicy
    from mate_client.policy import Image, Observation
    import io
    from PIL import Image as PilImage

    buffer = io.BytesIO()
    PilImage.new("RGB", (192, 64), (90, 120, 150)).save(buffer, format="JPEG")
    policy = LeRobotPolicy(str(checkpoint))
    assert [key for key, *_ in policy.images] == ["observation.images.ego_left", "observation.images.ego_right"]
    policy.reset("hand over the bottle")
    obs = Observation("ep", 1, 0, 1, "hand over the bottle", "focal", "bottle-handoff",
                      np.zeros(46, np.float32), Image(0, "head_stereo", "jpeg", 192, 64, buffer.getvalue()), 0)
    action = policy.act(obs)
    assert action.shape == (78,) and np.all(np.isfinite(action)), action
    # An observation without a frame (an episode's first ticks) reuses the last one.
    action = policy.act(dataclasses.replace(obs, image=None, tick=1, target_tick=2))
    assert action.shape == (78,) and np.all(np.isfinite(action)) and policy.missing_frames == 1

    out = work / "eval-act"
    shutil.rmtree(out, ignore_errors=True)
    ticks = 30
    served = (
        f"cmd:{sys.executable} -m mate_client.runner "
        f"{REPO / 'python/mate_client/examples/lerobot_policy.py'}:LeRobotPolicy {checkpoint} "
        "--robot {robot} --session {session} --connect {endpoint} --idle-exit-secs 10"
    )
    evaluated = subprocess.run(
        [
            str(mate_binary()), "eval", "--task", "bottle-handoff", "--policy", served,
            "--trials", "1", "--ticks", str(ticks), "--policy-timeout-secs", "60",
            "--json", "--out", str(out),
        ],
        # An error is its message, not a backtrace.
        capture_output=True, text=True, env={**os.environ, "RUST_BACKTRACE": "0"},
    )
    assert evaluated.returncode == 0, evaluated.stderr[-4000:]
    report = json.loads(evaluated.stdout)
    trial = report["results"][0]
    assert trial["outcome"] == "completed", report
    # The recording holds the ticks the policy drove: every state after the first applied a
    # fresh command of the focal robot's.
    recording = next((out / "trials").glob("*.mcap"))
    focal = 1  # bottle-handoff's second robot plays the focal role (sim-scenes/bottle-handoff.toml)
    fresh = 0
    with open(recording, "rb") as f:
        for schema, _c, _m, state in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            if schema.name == "mate.v1.RobotState" and state.robot_index == focal and 1 <= state.tick <= ticks:
                fresh += state.command_status == 1
    assert fresh == ticks, f"{fresh} of {ticks} ticks applied a fresh command of the policy's"
