"""The mate.v1 messages, built from the shipped descriptor set, and the protocol's keys."""

from __future__ import annotations

from importlib import resources

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

_POOL = descriptor_pool.DescriptorPool()


def _load() -> None:
    data = resources.files("mate_client").joinpath("mate_v1.binpb").read_bytes()
    files = list(descriptor_pb2.FileDescriptorSet.FromString(data).file)
    # Add each file after the files it imports.
    added: set[str] = set()
    while files:
        ready = [f for f in files if all(d in added for d in f.dependency)]
        if not ready:
            raise ValueError("mate_v1.binpb: unresolvable imports")
        for f in ready:
            _POOL.Add(f)
            added.add(f.name)
            files.remove(f)


_load()


def message(name: str):
    """The message class of `mate.v1.{name}`."""
    return message_factory.GetMessageClass(_POOL.FindMessageTypeByName(f"mate.v1.{name}"))


PolicyObservation = message("PolicyObservation")
PolicyAction = message("PolicyAction")
CameraFrame = message("CameraFrame")

ROOT = "mate/v1"


def observation_key(session: str, robot: int) -> str:
    """`robot/{r}/policy/obs` (mate-keyspace `Keys::policy_observation`)."""
    return f"{ROOT}/{session}/robot/{robot}/policy/obs"


def action_key(session: str, robot: int) -> str:
    """`robot/{r}/policy/action` (mate-keyspace `Keys::policy_action`)."""
    return f"{ROOT}/{session}/robot/{robot}/policy/action"


def encoding_of(name: str) -> str:
    """The Zenoh encoding every mesh put carries: `application/protobuf;mate.v1.{name}`."""
    return f"application/protobuf;mate.v1.{name}"
