#!/usr/bin/env python3
"""LeRobot's own writer on the frames of a mate-export dataset, for the export benchmark.

Reads a LeRobot v3.0 dataset written by `mate-export` (its parquet rows and its decoded video
frames, so both writers get the same frames), then times `LeRobotDataset.create` + `add_frame` +
`save_episode` + `finalize` writing them again with the same codec (h264 = libx264 through PyAV, crf 18, g 2,
yuv420p). The decoding happens before the clock starts. Prints one JSON line.

usage: bench_lerobot_writer.py DATASET [--codec h264|av1] [--out DIR]
"""

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import av  # noqa: E402
import numpy as np  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset")
    ap.add_argument("--codec", default="h264")
    ap.add_argument("--out")
    args = ap.parse_args()
    from lerobot.configs.video import RGBEncoderConfig
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    src = LeRobotDataset("mate/bench-src", root=args.dataset)
    info = json.loads((Path(args.dataset) / "meta" / "info.json").read_text())
    keep = ["observation.state", "action"] + src.meta.video_keys
    features = {k: v for k, v in info["features"].items() if k in keep}
    for k in src.meta.video_keys:
        features[k] = {"dtype": "video", "shape": features[k]["shape"], "names": features[k]["names"]}
    hf = src.hf_dataset.with_format(None)
    state = np.asarray(hf["observation.state"], dtype=np.float32)
    action = np.asarray(hf["action"], dtype=np.float32)
    episode_index = np.asarray(hf["episode_index"])
    frames = {}
    for key in src.meta.video_keys:
        files = sorted({src.meta.get_video_file_path(ep, key) for ep in range(src.meta.total_episodes)})
        decoded = []
        for rel in files:
            with av.open(str(Path(args.dataset) / rel)) as c:
                decoded.extend(f.to_ndarray(format="rgb24") for f in c.decode(video=0))
        frames[key] = decoded
    tasks = {int(ep["episode_index"]): ep["tasks"][0] for ep in src.meta.episodes}
    out = Path(args.out or tempfile.mkdtemp(prefix="lerobot-writer-")) / "ds"
    shutil.rmtree(out, ignore_errors=True)
    vcodec = "h264" if args.codec == "h264" else "libsvtav1"
    crf = 18 if args.codec == "h264" else 30
    encoder = RGBEncoderConfig(vcodec=vcodec, crf=crf, g=2, pix_fmt="yuv420p")
    start = time.perf_counter()
    ds = LeRobotDataset.create("mate/bench-lerobot", fps=src.meta.fps, features=features, root=out,
                               use_videos=True, rgb_encoder=encoder)
    for i in range(len(state)):
        frame = {"observation.state": state[i], "action": action[i], "task": tasks[int(episode_index[i])]}
        for key in src.meta.video_keys:
            frame[key] = frames[key][i]
        ds.add_frame(frame)
        if i + 1 == len(state) or episode_index[i + 1] != episode_index[i]:
            ds.save_episode()
    ds.finalize()
    wall = time.perf_counter() - start
    print(json.dumps({"writer": "lerobot", "frames": len(state), "wall_secs": wall,
                      "frames_per_sec": len(state) / wall,
                      "realtime_factor": len(state) / src.meta.fps / wall, "codec": vcodec}))


if __name__ == "__main__":
    main()
