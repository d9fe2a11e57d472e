#!/usr/bin/env python3
"""Decode a recorded MATE episode with third-party readers only (mcap + mcap-protobuf-support).

Checks that every message decodes with the schema embedded in the file, that every tick is
present exactly once and in order of log time (= sim time; repaired gaps are written later in the file), that each tick has one state per robot, and that commands
were recorded. Prints a JSON summary; exits 1 with the reason on the first violation.

usage: check_episode.py EPISODE.mcap [--robots N]
"""
import argparse
import json
import sys
from collections import Counter

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def fail(msg):
    print(f"check_episode: {msg}", file=sys.stderr)
    sys.exit(1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("path")
    ap.add_argument("--robots", type=int, default=2)
    args = ap.parse_args()
    ticks = []
    states = Counter()
    per_topic = Counter()
    commands = 0
    with open(args.path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        if summary is None:
            fail("file has no summary (not finalized)")
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            per_topic[channel.topic] += 1
            name = schema.name
            if name == "mate.v1.Tick":
                ticks.append(decoded.seq)
                if message.log_time != decoded.seq * decoded.period_nanos:
                    fail(f"tick {decoded.seq}: log time {message.log_time} is not sim time")
            elif name == "mate.v1.RobotState":
                states[decoded.tick] += 1
                if len(decoded.body_joint_position_rad) != 29 or len(decoded.hand_joint_position_rad) != 14:
                    fail(f"robot state at tick {decoded.tick} has the wrong joint counts")
            elif name == "mate.v1.Command":
                commands += 1
        metadata = {}
        for record in reader.iter_metadata():
            metadata[record.name] = dict(record.metadata)
    if not ticks:
        fail("no ticks")
    if ticks != list(range(len(ticks))):
        dup = [t for t, n in Counter(ticks).items() if n > 1]
        fail(f"ticks not each present once in order (duplicates {dup[:5]}, first {ticks[:5]})")
    bad = [t for t in ticks if states[t] != args.robots]
    if bad:
        fail(f"{len(bad)} ticks without {args.robots} robot states (first {bad[:5]})")
    if commands == 0:
        fail("no commands recorded")
    episode = metadata.get("mate.episode")
    if episode is None:
        fail("no mate.episode metadata")
    print(json.dumps({"ticks": len(ticks), "robot_states": sum(states.values()), "commands": commands,
                      "topics": dict(per_topic), "complete": episode.get("complete"),
                      "episode_id": episode.get("episode_id")}))


if __name__ == "__main__":
    main()
