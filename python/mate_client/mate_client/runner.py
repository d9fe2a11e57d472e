"""Serves a `Policy` to one robot of a running mesh over Zenoh (eclipse-zenoh)."""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import queue
import sys
from typing import Optional, Sequence

import numpy as np
import zenoh

from mate_client import layout, protocol
from mate_client.policy import Image, Observation, Policy


def to_observation(msg) -> Observation:
    image = None
    if msg.HasField("image"):
        f = msg.image
        image = Image(f.tick, f.camera, f.format, f.width, f.height, bytes(f.data))
    return Observation(
        episode_id=msg.episode_id,
        robot=msg.robot_index,
        tick=msg.tick,
        target_tick=msg.target_tick,
        instruction=msg.instruction,
        role=msg.role,
        task=msg.task,
        state=np.asarray(msg.state, np.float32),
        image=image,
        seq=msg.seq,
    )


def to_action(obs: Observation, out) -> "protocol.PolicyAction":
    """The answer to `obs`: `out` is one 78-D action or a (T, 78) chunk."""
    chunk = np.asarray(out, np.float32)
    if chunk.ndim == 1:
        chunk = chunk[None, :]
    msg = protocol.PolicyAction(
        episode_id=obs.episode_id,
        robot_index=obs.robot,
        observation_seq=obs.seq,
        start_tick=obs.target_tick,
        steps=chunk.shape[0],
    )
    # Sent as given: a wrong shape is the gateway's to reject and count, not ours to hide.
    msg.action.extend(chunk.reshape(-1).tolist())
    return msg


def zenoh_config(connect: Sequence[str] = (), listen: Sequence[str] = (), mode: str = "peer"):
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    # Only the endpoints given: no multicast scouting across the LAN.
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def serve(
    policy: Policy,
    robot: int,
    session: str = "demo",
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    mode: str = "peer",
    idle_exit_secs: Optional[float] = None,
    log=None,
) -> dict:
    """Answers robot `robot`'s observations until interrupted, or until `idle_exit_secs` pass
    without one after the first; returns counts of what was done."""
    counts = {"observations": 0, "answers": 0, "repeated": 0, "episodes": 0, "dropped": 0}
    episode = None
    answered = None
    # Samples go from Zenoh's callback thread into a bounded queue that this thread blocks on
    # (woken at once, rather than polling); the callback never blocks, a full queue drops and
    # counts (the gateway asks again).
    inbox: "queue.Queue" = queue.Queue(maxsize=64)

    def deliver(sample):
        try:
            inbox.put_nowait(sample.payload.to_bytes())
        except queue.Full:
            counts["dropped"] += 1

    with zenoh.open(zenoh_config(connect, listen, mode)) as z:
        publisher = z.declare_publisher(
            protocol.action_key(session, robot),
            encoding=zenoh.Encoding(protocol.encoding_of("PolicyAction")),
        )
        subscriber = z.declare_subscriber(protocol.observation_key(session, robot), deliver)
        if log:
            log(f"serving robot {robot} of session {session!r}")
        while True:
            try:
                # Waiting for the first observation is not idling.
                wait = idle_exit_secs if counts["observations"] > 0 else None
                payload = inbox.get(timeout=wait)
            except queue.Empty:
                break
            msg = protocol.PolicyObservation.FromString(payload)
            counts["observations"] += 1
            if answered is not None and answered[0] == (msg.episode_id, msg.seq):
                # The gateway asked again (our answer was lost, or it waited): the same answer,
                # without stepping the policy a second time.
                publisher.put(answered[1])
                counts["repeated"] += 1
                continue
            obs = to_observation(msg)
            if obs.episode_id != episode:
                episode = obs.episode_id
                counts["episodes"] += 1
                policy.reset(obs.instruction)
            out = policy.act(obs)
            payload = to_action(obs, out).SerializeToString()
            publisher.put(payload)
            answered = ((obs.episode_id, obs.seq), payload)
            counts["answers"] += 1
        subscriber.undeclare()
    return counts


def load_policy(spec: str, args: Sequence[str]) -> Policy:
    """`module:Class` (or `path/to/file.py:Class`), built with `args` as its arguments."""
    target, _, name = spec.rpartition(":")
    if target.endswith(".py"):
        spec_ = importlib.util.spec_from_file_location("user_policy", target)
        module = importlib.util.module_from_spec(spec_)
        spec_.loader.exec_module(module)
    else:
        module = importlib.import_module(target)
    return getattr(module, name)(*args)


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(
        prog="mate-policy", description="Serve a Python policy to one robot of a MATE mesh."
    )
    p.add_argument("policy", help="module:Class or file.py:Class (a mate_client.Policy)")
    p.add_argument("policy_args", nargs="*", help="arguments given to the policy's constructor")
    p.add_argument("--robot", type=int, required=True, help="the robot index to drive")
    p.add_argument("--session", default="demo", help="the mesh's session id")
    p.add_argument("--connect", action="append", default=[], help="Zenoh endpoint to connect to")
    p.add_argument("--listen", action="append", default=[], help="Zenoh endpoint to listen on")
    p.add_argument("--mode", default="peer", choices=["peer", "client"], help="Zenoh mode")
    p.add_argument(
        "--idle-exit-secs",
        type=float,
        default=None,
        help="exit once no observation came for this long after the first",
    )
    a = p.parse_args(argv)
    policy = load_policy(a.policy, a.policy_args)
    counts = serve(
        policy,
        a.robot,
        a.session,
        a.connect,
        a.listen,
        a.mode,
        a.idle_exit_secs,
        log=lambda m: print(m, file=sys.stderr, flush=True),
    )
    print(json.dumps(counts), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
