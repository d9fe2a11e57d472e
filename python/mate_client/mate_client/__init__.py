"""mate_client: drive one robot of a MATE mesh from Python through the policy protocol.

The gateway serving a robot publishes a `mate.v1.PolicyObservation` on
`mate/v1/{session}/robot/{r}/policy/obs` for every tick it must answer (46-D state, the robot's
newest egocentric camera frame, the instruction) and takes a `mate.v1.PolicyAction` back on
`.../policy/action`: one 78-D action or an action chunk. Subclass `Policy`, then serve it:

    from mate_client import Policy, serve

    class Still(Policy):
        def act(self, obs):
            return obs.hold()          # the standing action for this robot

    serve(Still(), robot=1, session="demo", connect=["tcp/127.0.0.1:7447"])

The protobuf messages are built at import time from the descriptor set the Rust side compiles
(`mate_v1.binpb`, kept byte-identical to `mate_proto::FILE_DESCRIPTOR_SET` by a test), so no
generated code can drift from the wire contract.
"""

from mate_client.layout import ACTION_DIM, STATE_DIM
from mate_client.policy import Observation, Policy
from mate_client.runner import serve

__all__ = ["ACTION_DIM", "STATE_DIM", "Observation", "Policy", "serve"]
