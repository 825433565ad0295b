"""A prehensile grip of the trolley's handle for the G1's fingerless hands (``G1Trolley-v0``, ``handle_grip=``).

The 29-DoF G1 ships rubber hands without fingers: in MuJoCo each palm is a sphere that can push on the handle's
bar but not close around it. The paper's S2 grasps the handle *prehensilely* (Sec. IV-B: any wrench on the palm,
no friction cone), as a hand with fingers does. ``handle_grip="prehensile"`` stands in for the closed fingers:

* **Engage**: a palm sphere whose surface comes within :data:`CAPTURE` [m] of the bar's surface is welded to the
  trolley where it is (a MuJoCo weld equality between the wrist-yaw link and the trolley's chassis, its relative
  pose the one at that instant): nothing moves when it engages.
* **Hold**: the weld transmits any force and moment, as the plan's prehensile contact assumes, up to the grip's
  strength: :data:`MAX_FORCE` [N] and :data:`MAX_MOMENT` [N m] on the weld (MuJoCo's constraint wrench, checked
  after every control step).
* **Slip**: a grip asked for more lets go (``info["handle_grip"]`` false, ``info["grip_releases"]`` counts it) and
  engages again only once the palm has been :data:`REGRASP_CLEARANCE` [m] clear of the bar: a palm that lost its
  grip must let go and come back, it does not re-weld while sliding.

The strength is a choice, that of a modest power grasp round a 3 cm bar (a human's is several times more), above
what the planner's prehensile push may ask of a palm (moments within 2 N m per axis,
``WholeBodyProblem.hand_moment_max``, 3.5 N m in all) and what the tracker's QP may (``TrackingGains.handle_force_max``
80 N and ``handle_moment_max`` 3 N m per axis). ``"none"`` (the default) leaves the palms as spheres, with their
friction only.
"""

from __future__ import annotations

import mujoco
import numpy as np

from locoman.envs import constants as c

HANDLE_GRIPS: tuple[str, ...] = ("none", "prehensile")
CAPTURE = 0.005  # [m] palm-sphere surface to bar surface at which a grip engages
MAX_FORCE = 150.0  # [N] weld force beyond which a grip slips
MAX_MOMENT = 6.0  # [N m] weld moment beyond which a grip slips
REGRASP_CLEARANCE = 0.02  # [m] how far off the bar's surface a slipped palm must go before it can grip again


def add_grip_welds(spec: mujoco.MjSpec, trolley: str) -> None:
    """Two inactive welds, wrist-yaw link (left, right) to the trolley's chassis body, named ``{hand}_grip``."""
    for body, hand in zip(c.HAND_BODIES, c.HAND_SITES, strict=True):
        spec.add_equality(
            name=f"{hand}_grip",
            type=mujoco.mjtEq.mjEQ_WELD,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            name1=body,
            name2=trolley,
            active=False,
        )


class HandleGrip:
    """The grip state machine of the module docstring on a compiled model (one per env)."""

    def __init__(self, model: mujoco.MjModel, trolley: str, bar_geom: str):
        self.model = model
        self.eq = np.array([model.equality(f"{h}_grip").id for h in c.HAND_SITES])
        self.hand_bodies = np.array([model.body(b).id for b in c.HAND_BODIES])
        self.palms = np.array([model.geom(g).id for g in c.HAND_GEOMS])
        self.trolley = model.body(trolley).id
        self.bar = model.geom(bar_geom).id
        self.releases = 0
        self._armed = np.ones(2, bool)  # may engage (cleared by a slip until the palm is clear of the bar)

    def reset(self, data: mujoco.MjData) -> None:
        data.eq_active[self.eq] = 0
        self.releases = 0
        self._armed[:] = True

    def held(self, data: mujoco.MjData) -> np.ndarray:
        """(2,) bool: the left and right palms grip the handle."""
        return data.eq_active[self.eq].astype(bool)

    def gap(self, data: mujoco.MjData) -> np.ndarray:
        """(2,) distance [m] from each palm sphere's surface to the bar's surface (negative: penetrating)."""
        p, r = data.geom_xpos[self.bar], self.model.geom_size[self.bar]
        axis = data.geom_xmat[self.bar].reshape(3, 3)[:, 2]  # a capsule's axis is its local z
        out = np.empty(2)
        for i, g in enumerate(self.palms):
            d = data.geom_xpos[g] - p
            s = np.clip(d @ axis, -r[1], r[1])  # nearest point on the bar's segment (half length r[1])
            out[i] = np.linalg.norm(d - s * axis) - r[0] - self.model.geom_size[g][0]
        return out

    def wrench(self, data: mujoco.MjData, i: int) -> tuple[float, float]:
        """(|force| [N], |moment| [N m]) the grip of palm ``i`` applied in the last physics step (zero when it
        does not grip)."""
        f = data.efc_force[(data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY) & (data.efc_id == self.eq[i])]
        # The weld's rotation rows act through half the angular-velocity Jacobian (its quaternion error): their
        # forces are twice the moment.
        return (float(np.linalg.norm(f[:3])), 0.5 * float(np.linalg.norm(f[3:6]))) if len(f) else (0.0, 0.0)

    def update(self, data: mujoco.MjData) -> None:
        """After a control step: slip the grips asked for more than their strength, engage the palms on the bar."""
        held, gap = self.held(data), self.gap(data)
        for i in range(2):
            if held[i]:
                force, moment = self.wrench(data, i)
                if force > MAX_FORCE or moment > MAX_MOMENT:
                    data.eq_active[self.eq[i]] = 0
                    self.releases += 1
                    self._armed[i] = False
                continue
            if not self._armed[i]:
                self._armed[i] = gap[i] > REGRASP_CLEARANCE
            elif gap[i] <= CAPTURE:
                self._engage(data, i)

    def release(self, data: mujoco.MjData) -> None:
        """Let go with both palms (a teleport: the welds' poses no longer hold)."""
        data.eq_active[self.eq] = 0

    def _engage(self, data: mujoco.MjData, i: int) -> None:
        """Weld palm ``i`` to the trolley at their present relative pose, about the palm sphere's centre (MuJoCo's
        weld data: the weld point in the trolley's frame, the same point in the wrist link's frame, the trolley's
        attitude relative to the wrist link, torque scale 1), so that its wrench is the grip's at the palm."""
        a, b = self.hand_bodies[i], self.trolley
        centre = data.geom_xpos[self.palms[i]]
        rel_q, inv_a = np.zeros(4), np.zeros(4)
        mujoco.mju_negQuat(inv_a, data.xquat[a])
        mujoco.mju_mulQuat(rel_q, inv_a, data.xquat[b])
        row = self.model.eq_data[self.eq[i]]
        row[:] = 0.0
        row[0:3] = data.xmat[b].reshape(3, 3).T @ (centre - data.xpos[b])
        row[3:6] = data.xmat[a].reshape(3, 3).T @ (centre - data.xpos[a])
        row[6:10] = rel_q
        row[10] = 1.0  # torquescale
        data.eq_active[self.eq[i]] = 1

    @property
    def armed(self) -> np.ndarray:
        """(2,) bool: each palm may grip (false after a slip until it has left the bar)."""
        return self._armed.copy()

    @armed.setter
    def armed(self, value) -> None:
        self._armed[:] = np.asarray(value, bool)

    def poses(self) -> np.ndarray:
        """(2, 11) the welds' data (saved with the env's state: a restored grip holds where it was made)."""
        return self.model.eq_data[self.eq, :11].copy()

    def set_poses(self, poses: np.ndarray) -> None:
        self.model.eq_data[self.eq, :11] = poses
