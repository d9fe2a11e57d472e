"""The 46-D state and 78-D action layout (mate_proto::layout, GR00T `unitree_g1_sonic`)."""

STATE_DIM = 46
ACTION_DIM = 78

# State: body joints 29 (legs 12 | waist 3 | arms 14) | hands 14 | projected gravity 3.
STATE_BODY = slice(0, 29)
STATE_HANDS = slice(29, 43)
STATE_PROJECTED_GRAVITY = slice(43, 46)

# Action: base velocity (vx, vy, yaw rate) 3 | base height 1 | torso roll, pitch 2 |
# body joint targets 29 | body joint velocities 29 | left hand 7 | right hand 7.
ACTION_BASE_VELOCITY = slice(0, 3)
ACTION_BASE_HEIGHT = 3
ACTION_TORSO = slice(4, 6)
ACTION_BODY_TARGET = slice(6, 35)
ACTION_BODY_VELOCITY = slice(35, 64)
ACTION_HANDS = slice(64, 78)

# The G1's standing pelvis height (sim-scenes/robots/g1.toml `standing_base_height_m`).
STANDING_BASE_HEIGHT_M = 0.778
