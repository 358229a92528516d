"""Bench2Drive's route commands (CARLA ``RoadOption``) and their mapping onto vlga's 3-class command.

Annotations store ``command_near`` as the ``RoadOption`` value: -1 VOID, 1 LEFT, 2 RIGHT, 3 STRAIGHT,
4 LANEFOLLOW, 5 CHANGELANELEFT, 6 CHANGELANERIGHT. The 6-way index kept beside vlga's command is
``value - 1`` with VOID read as LANEFOLLOW (what the Bench2Drive UniAD/VAD agents feed their models).

On Bench2Drive the command is this route command in training (``command_near`` of the frame) and when
driving (the ``RoadOption`` of the agent's route target), both through `three_way_command`, so the model
is trained on the input it gets in CARLA. nuScenes has no route, so there the command is read off the
future trajectory (`vlga.data.targets.driving_command`); the two conventions disagree while stopped before
a turn (the route already says LEFT), on curves (the trajectory says a turn) and on lane changes.
"""

from __future__ import annotations

from vlga.conventions.horizon import LEFT, RIGHT, STRAIGHT

#: 6-way Bench2Drive command names, by index.
B2D_COMMANDS: tuple[str, ...] = (
    "left", "right", "straight", "lanefollow", "changelaneleft", "changelaneright")
_VOID, _LANEFOLLOW = -1, 4

#: 6-way index -> vlga 3-class command: a lane change is a turn to its side, as a ~3.5 m sideways move is
#: for the trajectory rule (final |x| >= 2 m); lane follow and straight are straight.
_THREE_WAY = (LEFT, RIGHT, STRAIGHT, STRAIGHT, LEFT, RIGHT)


def b2d_command_index(road_option: int) -> int:
    """CARLA ``RoadOption`` value -> 6-way index in [0, 5]; raises ValueError on unknown values."""
    value = _LANEFOLLOW if int(road_option) == _VOID else int(road_option)
    if not 1 <= value <= len(B2D_COMMANDS):
        raise ValueError(f"unknown RoadOption value {road_option} (expected -1 or 1..6)")
    return value - 1


def three_way_command(road_option: int) -> int:
    """CARLA ``RoadOption`` value -> vlga command 0 right, 1 left, 2 straight: Bench2Drive's command in
    training (the frame's ``command_near``) and driving (the route target's option)."""
    return _THREE_WAY[b2d_command_index(road_option)]
