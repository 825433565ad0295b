"""The paper's two long-horizon scenarios (Sec. V): S1 basket retrieval and S2 trolley pushing.

The geometry is chosen so that the paper's long-horizon reasoning is needed, and ``tests/test_tasks.py``
checks it against the G1 model:

* S1: the basket's grasp points sit higher above the floor than the G1's shoulder height plus its arm length
  (out of reach from the floor, flat-footed), but within reach when standing on the box placed at its target
  in front of the shelf; the box top holds both soles.
* S2: the box fits on the trolley platform; the handle is at the G1's forearm height when standing.
"""

from __future__ import annotations

import dataclasses
import math

from locoman.tasks.spec import (
    BasketObject,
    BoxObject,
    ParameterGrid,
    Placement,
    Scenario,
    ShelfObject,
    Subtask,
    TableObject,
    TrolleyObject,
)

# ------------------------------------------------------------------------------------------------------------
# S1: basket retrieval. The shelf faces the robot (its open front points to -x in the world).
# ------------------------------------------------------------------------------------------------------------
S1_SHELF = ShelfObject(name="shelf", size=(0.30, 0.80, 1.45), pos=(2.40, 0.0), yaw=math.pi)
S1_BOX = BoxObject(name="box", size=(0.36, 0.44, 0.22), mass=5.0, pos=(1.00, 0.80, 0.0), yaw=0.0)
# The basket fills the shelf's top board; its grasp points are the rim centres of its side (+-y) walls.
S1_BASKET = BasketObject(name="basket", size=(0.30, 0.46, 0.18), mass=0.8, pos=(2.40, 0.0, 1.45), yaw=0.0)
# The box ends up in front of the shelf, its far face 2 cm from the shelf front, long side across.
S1_BOX_TARGET = Placement(object="box", pos=(2.40 - 0.15 - 0.02 - 0.18, 0.0, 0.0), yaw=0.0)

BASKET_RETRIEVAL = Scenario(
    name="basket_retrieval",
    description=(
        "S1: fetch a laundry basket from the top of a shelf. It is out of reach from the floor, so the robot "
        "carries a box to the shelf, steps on it and lifts the basket."
    ),
    objects=(S1_SHELF, S1_BOX, S1_BASKET),
    subtasks=(
        Subtask("box_picked", "pick up the box from the floor", "box", ("left_hand", "right_hand")),
        Subtask("box_placed", "place the box in front of the shelf", "box", ("left_hand", "right_hand"), S1_BOX_TARGET),
        Subtask("on_box", "step on the box", "box", ("left_foot", "right_foot")),
        Subtask(
            "basket_lifted",
            "grab the laundry basket from the top of the shelf",
            "basket",
            ("left_hand", "right_hand", "left_foot", "right_foot"),
        ),
    ),
    grid=ParameterGrid(box_masses=(2.5, 5.0), robot_yaws=(0.0, 0.6, 1.2)),
    manipulated_box="box",
    robot_start=(0.0, 0.0),
    scene_camera_pos=(0.2, -1.9, 2.1),
    scene_camera_target=(1.7, 0.35, 0.75),
    extras={"lift_height": 0.05},
    wide_grid=ParameterGrid(box_masses=(2.5, 3.7, 5.0), robot_yaws=(0.0, 0.6, 1.2, -0.9)),
)

# ------------------------------------------------------------------------------------------------------------
# S2: trolley pushing. The trolley's handle is at its rear (-x); pushing moves it along +x.
# ------------------------------------------------------------------------------------------------------------
S2_TABLE = TableObject(name="table", top_size=(0.60, 0.80, 0.04), height=0.72, pos=(1.30, -0.90))
# The box stands at the table's front edge (x = 1.0), within the G1's reach from in front of the table.
S2_BOX = BoxObject(name="box", size=(0.30, 0.36, 0.24), mass=5.0, pos=(1.15, -0.90, 0.72), yaw=0.0)
S2_TROLLEY = TrolleyObject(
    name="trolley",
    platform_size=(0.70, 0.50, 0.03),
    platform_height=0.26,
    mass=8.0,
    pos=(1.30, 0.80),
    yaw=0.0,
    handle_height=0.88,
)
# Where the box is put on the trolley: from the trolley's right (-y) side, turned a quarter (its grasp faces along
# the trolley's axis), its near face 3 cm inside the platform's edge. The G1 reaches neither over the handle at the
# rear nor to the platform's centre from its side; the planner places it so (planner_agent/trolley_scenario.py), and
# perception's scene for the subtask (its synthetic demonstrator) shows it so.
S2_BOX_ON_TROLLEY = Placement(
    object="box",
    pos=(
        S2_TROLLEY.pos[0],
        S2_TROLLEY.pos[1] - S2_TROLLEY.platform_size[1] / 2 + S2_BOX.size[0] / 2 + 0.03,
        S2_TROLLEY.platform_height,
    ),
    yaw=math.pi / 2,
)

TROLLEY_PUSHING = Scenario(
    name="trolley",
    description=("S2: put a box from a table onto a trolley, grasp the trolley's handle and push the trolley forward."),
    objects=(S2_TABLE, S2_BOX, S2_TROLLEY),
    subtasks=(
        Subtask("box_picked", "pick up the box from the table", "box", ("left_hand", "right_hand")),
        Subtask(
            "box_on_trolley",
            "place the box on the trolley",
            "box",
            ("left_hand", "right_hand"),
            S2_BOX_ON_TROLLEY,
        ),
        Subtask("trolley_grasped", "grab the handle of the trolley", "trolley", ("left_hand", "right_hand")),
        Subtask("trolley_pushed", "push the trolley forward", "trolley", ("left_hand", "right_hand")),
    ),
    grid=ParameterGrid(box_masses=(2.5, 5.0, 7.5), robot_yaws=(0.0, 0.6, 1.2, -0.6, -1.2)),
    manipulated_box="box",
    robot_start=(0.0, 0.0),
    scene_camera_pos=(0.0, -2.3, 2.0),
    scene_camera_target=(1.3, 0.0, 0.45),
    extras={"lift_height": 0.05, "push_distance": 1.0},
    wide_grid=ParameterGrid(box_masses=(2.5, 3.7, 5.0, 7.5), robot_yaws=(-1.2, -0.6, 0.0, 0.6, 1.2)),
)

SCENARIOS: dict[str, Scenario] = {s.name: s for s in (BASKET_RETRIEVAL, TROLLEY_PUSHING)}

#: The range of :func:`trolley_pushing`'s deck heights [m]: above the wheels (0.12 m tall) and the platform's own
#: thickness, and 0.1 m below the handle bar.
S2_PLATFORM_HEIGHTS = (0.2, S2_TROLLEY.handle_height - 0.1)


def trolley_pushing(platform_height: float | None = None) -> Scenario:
    """S2 with the trolley's deck at ``platform_height`` [m] (None: :data:`TROLLEY_PUSHING`'s 0.26 m); the box's
    target on the deck moves up with it. A variant for the planner's execution in physics: setting the 5 kg box down
    on the 0.26 m deck from a squat, the tracked robot falls (``benchmarks/execution.py --cases s2_squat``); on a
    0.45 m deck it bows instead (``--cases s2_deck``)."""
    if platform_height is None or platform_height == S2_TROLLEY.platform_height:
        return TROLLEY_PUSHING
    lo, hi = S2_PLATFORM_HEIGHTS
    if not lo <= platform_height <= hi:
        raise ValueError(
            f"platform_height must be in [{lo}, {hi:.2f}] m (wheels below, handle above), got {platform_height}"
        )
    trolley = dataclasses.replace(S2_TROLLEY, platform_height=float(platform_height))
    target = dataclasses.replace(S2_BOX_ON_TROLLEY, pos=(*S2_BOX_ON_TROLLEY.pos[:2], trolley.platform_height))
    return dataclasses.replace(
        TROLLEY_PUSHING,
        objects=tuple(trolley if o.name == trolley.name else o for o in TROLLEY_PUSHING.objects),
        subtasks=tuple(
            dataclasses.replace(s, target=target) if s.target == S2_BOX_ON_TROLLEY else s
            for s in TROLLEY_PUSHING.subtasks
        ),
    )


def get_scenario(name: str) -> Scenario:
    """The scenario called ``name``; the error lists the valid names."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise KeyError(f"unknown scenario {name!r}; valid: {sorted(SCENARIOS)}") from None
