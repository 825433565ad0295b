"""Collision geometry for the trajectory optimization (paper Sec. IV-D, eqs. 11-13).

Obstacles are boxes (axis-aligned, world frame); robot parts are spheres on bodies. The *scaled penetration*
``p = d^2 - 1`` of a sphere centre into an obstacle uses a superellipsoid of exponent ``order`` fitted to the box
inflated by the sphere radius: smooth, and close to the box for a large ``order`` (at order 8 the box's edges are
inside it; at order 4 its corners are cut by ~16 %). ``p < 0`` means penetration. Where the sphere rounds an edge
or a corner, the superellipsoid is not the sphere's true keep-out (the box grown by the radius, its edges rounded
with it): :func:`superellipsoid_error` measures by how much. With the rows' order 8, a 4.5 cm robot sphere on the
boundary of the held S2 box (0.30 x 0.36 x 0.24 m) can be 10.1 mm inside the box at a corner (tests); order 16
would leave 0.5 mm there and keep it up to 10.7 mm further out than needed elsewhere. An obstacle of
``shape="rounded_box"`` uses the true keep-out instead (:func:`rounded_box_penetration`, a smoothed signed distance:
exact to a fraction of a millimetre, with a gradient out of the box inside it; opt-in).

Each obstacle keeps the robot out in one of the paper's three forms (:attr:`Obstacle.form`):

* ``"hard"``, eq. (11): ``p >= 0``, a constraint row per robot sphere;
* ``"penalty"``, eq. (12): ``L_pen = w_pen min(p, 0)^2`` added to the node's cost (no row; the paper writes no
  weight, :data:`PENALTY_WEIGHT` is locoman's);
* ``"homotopy"``, eq. (13): ``alpha p~ + (1 - alpha) p >= 0`` with ``alpha`` in [0, 1] a decision variable of
  each node, driven to zero by ``L_hom = w_hom alpha^2`` (``w_hom`` = 2e2, the paper's). ``p~`` is the scaled
  penetration into the smooth alternative body, the ellipsoid through the inflated box's corners
  (:func:`ellipsoid_penetration`): it contains the box, so at ``alpha = 1`` the robot keeps out of a larger,
  smooth body, and as ``alpha`` falls the row becomes the box's.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as cs
import numpy as np

# The robot parts an obstacle can keep out (eq. 11): the swing feet's toe, heel and mid-sole spheres
# (:data:`FOOT_SPHERES`, while swinging), the shins (:data:`SHIN_SPHERES`), the thighs (:data:`THIGH_SPHERES`), the
# arms, torso and pelvis (:data:`COLLISION_SPHERES`), the arms finer (:data:`ARM_SPHERES`) and the palms (out of an
# object they grasp only while not grasping).
PARTS = ("feet", "shins", "thighs", "upper_body", "arms", "palms")
FORMS = ("hard", "penalty", "homotopy")  # eqs. (11), (12), (13)
# The keep-out's geometry (Obstacle.shape): the order-8 superellipsoid of scaled_penetration or the exact rounded box
# of rounded_box_penetration.
SHAPES = ("superellipsoid", "rounded_box")
PENALTY_WEIGHT = 1e3  # w_pen of eq. (12) (the paper gives none): 1 cm into a 0.2 m box costs ~1e1, Table I's scale
HOMOTOPY_WEIGHT = 2e2  # w_hom of eq. (13b), the paper's


@dataclass(frozen=True)
class Obstacle:
    """A box-shaped body to keep the robot's ``parts`` (:data:`PARTS`) out of: ``centre`` (world) and ``half``
    extents [m] along its axes, turned by ``yaw`` [rad] about the vertical (a fixed one; 0: axis-aligned);
    ``attached_to``: an object of the problem whose centre and yaw it follows (the manipulated box itself), None for
    a fixed one; ``form``: how it keeps them out (:data:`FORMS`: eq. 11, 12 or 13);
    ``weight``: ``w_pen`` of a penalty, ``w_hom`` of a homotopy (None: :data:`PENALTY_WEIGHT`,
    :data:`HOMOTOPY_WEIGHT`); ``shape`` (:data:`SHAPES`): the scaled penetration ``p`` its form keeps >= 0, the
    order-8 superellipsoid (:func:`scaled_penetration`, the default) or the exact keep-out
    (:func:`rounded_box_penetration`)."""

    name: str
    centre: tuple[float, float, float]
    half: tuple[float, float, float]
    parts: tuple[str, ...] = PARTS
    attached_to: str | None = None
    form: str = "hard"
    weight: float | None = None
    yaw: float = 0.0
    shape: str = "superellipsoid"

    def __post_init__(self):
        unknown = set(self.parts) - set(PARTS)
        if unknown:
            raise ValueError(f"obstacle {self.name!r}: unknown parts {sorted(unknown)}; valid: {list(PARTS)}")
        if self.form not in FORMS:
            raise ValueError(f"obstacle {self.name!r}: unknown form {self.form!r}; valid: {list(FORMS)}")
        if self.shape not in SHAPES:
            raise ValueError(f"obstacle {self.name!r}: unknown shape {self.shape!r}; valid: {list(SHAPES)}")
        if self.weight is not None and not (self.form != "hard" and self.weight > 0):
            raise ValueError(f"obstacle {self.name!r}: a weight > 0 is for the penalty and homotopy forms only")

    def local(self, point):
        """``point`` (world, casadi or numpy) and the centre to test it against, in the axes of this fixed
        obstacle (world axes when it is axis-aligned)."""
        if self.yaw == 0.0:
            return point, np.asarray(self.centre)
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ (point - np.asarray(self.centre)), np.zeros(3)

    def penetration(self, point, centre, radius):
        """The scaled penetration (``< 0``: inside) of a sphere (``point``, ``radius`` [m]) into this obstacle with
        its centre at ``centre`` (in its axes: :meth:`local`), by its :attr:`shape`."""
        if self.shape == "rounded_box":
            return rounded_box_penetration(point, centre, self.half, radius)
        return scaled_penetration(point, centre, self.half, radius, order=8)

    @property
    def cost_weight(self) -> float:
        """``w_pen`` (eq. 12) or ``w_hom`` (eq. 13b) [1]; 0 for a hard obstacle."""
        default = {"hard": 0.0, "penalty": PENALTY_WEIGHT, "homotopy": HOMOTOPY_WEIGHT}[self.form]
        return default if self.weight is None else self.weight


# Robot collision spheres: (body, offset in the body frame [m], radius [m]). The palms (hand spheres) are the
# grasping contacts and are not listed.
COLLISION_SPHERES = (
    *((f"{s}_shoulder_yaw_link", (0.0, 0.0, -0.05), 0.045) for s in ("left", "right")),
    *((f"{s}_elbow_link", (0.0, 0.0, 0.0), 0.045) for s in ("left", "right")),
    *((f"{s}_elbow_link", (0.05, 0.0, -0.005), 0.04) for s in ("left", "right")),
    *((f"{s}_wrist_roll_link", (0.0, 0.0, 0.0), 0.035) for s in ("left", "right")),
    *((f"{s}_wrist_yaw_link", (0.0, 0.0, 0.0), 0.035) for s in ("left", "right")),
    ("torso_link", (0.03, 0.0, 0.15), 0.12),
    ("torso_link", (0.008, 0.0, 0.385), 0.09),  # the head (its mesh: centre z 0.385, half sizes 0.07 0.078 0.104)
    ("pelvis", (0.0, 0.0, -0.05), 0.11),
)

# Arm spheres (``"arms"``, for a box held in the palms), finer than COLLISION_SPHERES' on the arms: the upper arm
# below the shoulder (the shoulder-roll link's mesh: z -0.121 ... 0.021, y -0.051 ... 0.056), which those leave
# out, and the wrist links, whose meshes are +-0.03 m square in section (0.042 m to a corner) from the roll link's
# origin to the hand, where COLLISION_SPHERES has 3.5 cm spheres 8.4 cm apart. In the 100 Hz replay of the S2
# carry a forearm rounding the held box's edge cut 14.5 mm into it between those.
ARM_SPHERES = tuple(
    (f"{s}_{body}", offset, radius)
    for s in ("left", "right")
    for body, offset, radius in (
        ("shoulder_roll_link", (0.0, 0.0, -0.03), 0.055),
        ("shoulder_roll_link", (0.0, 0.0, -0.09), 0.05),
        ("wrist_roll_link", (0.0, 0.0, 0.0), 0.044),
        ("wrist_pitch_link", (0.005, 0.0, 0.0), 0.044),
        ("wrist_yaw_link", (0.0, 0.0, 0.0), 0.044),
    )
)


def superellipsoid_error(half, radius: float, order: int, samples: int = 100_000, seed: int = 0):
    """(deepest, widest) [m]: over sphere centres on the boundary ``p = 0`` of :func:`scaled_penetration` (sampled
    along ``samples`` random directions), the deepest the sphere of ``radius`` reaches into the box of ``half``
    extents [m], and the largest gap it keeps from the box beyond contact."""
    d = np.random.default_rng(seed).normal(size=(samples, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    half = np.asarray(half, float)
    x = d * np.sum((np.abs(d) / (half + radius)) ** order, axis=1, keepdims=True) ** (-1.0 / order)
    gap = _boundary_gaps(x, half)
    return float(max(radius - gap.min(), 0.0)), float(max(gap.max() - radius, 0.0))


def _boundary_gaps(x: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance [m] of sphere centres ``x`` (n, 3) from the box of ``half`` extents (negative inside)."""
    inside = np.all(np.abs(x) <= half, axis=1)
    outside = np.linalg.norm(np.maximum(np.abs(x) - half, 0), axis=1)
    return np.where(inside, -np.min(half - np.abs(x), axis=1), outside)


def rounded_box_error(half, radius: float, samples: int = 20_000, seed: int = 0):
    """(deepest, widest) [m] of :func:`rounded_box_penetration` as :func:`superellipsoid_error` measures them (its
    ``p = 0`` boundary found by bisection along ``samples`` random directions)."""
    d = np.random.default_rng(seed).normal(size=(samples, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    half = np.asarray(half, float)
    x_ = cs.SX.sym("x", 3)
    p = cs.Function("p", [x_], [rounded_box_penetration(x_, np.zeros(3), half, radius)]).map(samples)
    lo, hi = np.zeros(samples), np.full(samples, 2.0 * float(np.linalg.norm(half + radius)))
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        out = np.asarray(p((d * mid[:, None]).T)).ravel() < 0.0
        lo, hi = np.where(out, mid, lo), np.where(out, hi, mid)
    gap = _boundary_gaps(d * lo[:, None], half)
    return float(max(radius - gap.min(), 0.0)), float(max(gap.max() - radius, 0.0))


def scaled_penetration(point, centre, half, radius, order: int = 4):
    """Scaled penetration ``p = d^2 - 1`` of a sphere (centre ``point``, ``radius`` [m]) into the box
    (``centre``, ``half`` extents [m]); casadi or numpy inputs."""
    x = (point - centre) / (np.asarray(half) + radius)
    return cs.power(cs.sum1(cs.power(x, order)), 2.0 / order) - 1.0


ROUNDED_BOX_SMOOTHING = 0.005  # [m] softplus / log-sum-exp smoothing of :func:`rounded_box_penetration`


def rounded_box_penetration(point, centre, half, radius, smoothing: float = ROUNDED_BOX_SMOOTHING):
    """Scaled penetration of a sphere (centre ``point``, ``radius`` [m]) into the box (``centre``, ``half`` extents
    [m]) from the sphere centre's smoothed signed distance ``s`` to the box: ``p = 2 (s - radius) / (min(half) +
    radius)``, scaled like :func:`scaled_penetration` at a face. Its ``p = 0`` boundary is the sphere's true keep-out
    (the box grown by the radius, edges and corners rounded with it) to a fraction of a millimetre, where the
    superellipsoid's cuts into the box at its corners or keeps the sphere out beyond contact; inside the box the
    distance is the largest of the axes' ``|x_i| - half_i`` (log-sum-exp), so the gradient points out of the box
    everywhere (the exact distance outside alone has none inside). ``smoothing`` [m]: of ``|x|``, of the
    ``max(., 0)`` per axis (softplus) and of the inside's max (casadi or numpy inputs)."""
    eps = smoothing
    x = point - centre
    a = [cs.sqrt(x[i] ** 2 + (0.2 * eps) ** 2) - 0.2 * eps - half[i] for i in range(3)]  # |x_i| - half_i

    def softplus(u):
        return eps * cs.log1p(cs.exp(u / eps))

    outside = cs.sqrt(sum(softplus(u) ** 2 for u in a) + 1e-8) - 1e-4
    top = cs.fmax(cs.fmax(a[0], a[1]), a[2])  # log-sum-exp of the a_i, shifted by their max for range
    inner = top + eps * cs.log(sum(cs.exp((u - top) / eps) for u in a))
    s_ = outside - softplus(-inner)
    return 2.0 * (s_ - radius) / (float(np.min(half)) + radius)


def ellipsoid_penetration(point, centre, half, radius):
    """Scaled penetration ``p~`` of a sphere into the ellipsoid through the corners of the box (``centre``,
    ``half`` extents [m]) inflated by ``radius`` [m]: semi-axes ``sqrt(3) (half + radius)``, so it contains the
    box (eq. 13's smooth alternative body; casadi or numpy inputs)."""
    x = (point - centre) / (np.sqrt(3.0) * (np.asarray(half) + radius))
    return cs.sumsqr(x) - 1.0


def penetration_penalty(p, weight: float):
    """Eq. (12): ``weight min(p, 0)^2`` (casadi)."""
    return weight * cs.fmin(p, 0.0) ** 2


def homotopy_row(p_smooth, p, alpha):
    """Eq. (13a): ``alpha p~ + (1 - alpha) p`` (>= 0 keeps out)."""
    return alpha * p_smooth + (1.0 - alpha) * p


# Swing-foot spheres: (offset in the ankle-roll frame [m], radius [m]) at the toe, the heel and mid-sole, reaching
# down to the sole plane (z = -0.035) and past the toe and heel contact spheres (x 0.12 / -0.05).
FOOT_SPHERES = (((0.12, 0.0, -0.015), 0.02), ((-0.05, 0.0, -0.015), 0.02), ((0.035, 0.0, -0.015), 0.02))

# Shin spheres: (offset in the knee-link frame [m], radius [m]) along the shin mesh (its bounding box: centre
# (0.012, 0, -0.123), half sizes (0.048, 0.057, 0.193)); a knee bent over a box edge is what they catch.
SHIN_SPHERES = (((0.012, 0.0, 0.0), 0.05), ((0.012, 0.0, -0.12), 0.05), ((0.012, 0.0, -0.24), 0.045))

# Thigh spheres: (offset in the hip-yaw-link frame [m], radius [m]) from the hip down to the knee along the thigh's
# collision mesh (its convex hull: x -0.127 ... 0.052, y +-0.045, z -0.226 ... 0, slanting back toward the knee at
# (-0.078, 0, -0.177)); a hip in a squat over a box it lowers is what they catch.
THIGH_SPHERES = (((0.0, 0.0, -0.03), 0.055), ((-0.03, 0.0, -0.10), 0.055), ((-0.065, 0.0, -0.17), 0.06))


# Self-collision proxies, from the G1 collision meshes' bounding boxes (body frame [m]): pairs of spheres that must
# stay apart (hands and wrists vs hips, eq. 11 as ``|p_a - p_b|^2 / (r_a + r_b)^2 - 1 >= 0``), and arm spheres
# that must stay out of the torso box (the torso mesh's bounding box in the torso frame).
def _side(s: str, y: float) -> float:
    return y if s == "left" else -y


#: Each hand's wrist links as spheres (the palm sphere aside): what must stay off a bar the palm pushes on.
WRIST_SPHERES = {
    f"{s}_hand": ((f"{s}_wrist_yaw_link", (0.021, 0.0, 0.0), 0.04), (f"{s}_wrist_pitch_link", (0.023, 0.0, 0.0), 0.035))
    for s in ("left", "right")
}
SELF_SPHERE_PAIRS = tuple(
    (a, b)
    for s in ("left", "right")
    for a in ((f"{s}_wrist_yaw_link", (0.10, 0.0, 0.0), 0.04), *WRIST_SPHERES[f"{s}_hand"])
    for b in (
        (f"{s}_hip_roll_link", (0.036, 0.0, -0.02), 0.055),
        (f"{s}_hip_roll_link", (0.036, 0.0, -0.11), 0.055),
        (f"{s}_hip_pitch_link", (0.0, _side(s, 0.047), -0.026), 0.05),
    )
)
# Leg proxies (the paper's S2 "knees when walking to the trolley"): one shin against the other, which a turning
# walk crosses (measured: knees 2 cm into each other in a 0.6 rad turn toward the S2 box).
# The shins only: the feet's own spheres would forbid the footsteps of a tight turn, which are fixed in the TO.
_LEG_SPHERES = {side: tuple((f"{side}_knee_link", off, rad) for off, rad in SHIN_SPHERES) for side in ("left", "right")}
LEG_SPHERE_PAIRS = tuple((a, b) for a in _LEG_SPHERES["left"] for b in _LEG_SPHERES["right"])
# Wrists vs thighs (same side): the wrist spheres of SELF_SPHERE_PAIRS against THIGH_SPHERES, for a bow with the
# hands low beside the legs (the S2 place solved holistically swept the right wrist 2.4 cm into the right thigh).
WRIST_THIGH_PAIRS = tuple(
    (a, (f"{s}_hip_yaw_link", off, rad))
    for s in ("left", "right")
    for a in dict.fromkeys(pair[0] for pair in SELF_SPHERE_PAIRS if pair[0][0].startswith(s))
    for off, rad in THIGH_SPHERES
)
TORSO_BOX = ("torso_link", (0.005, 0.0, 0.148), (0.078, 0.11, 0.164))
TORSO_KEEP_OUT = tuple(
    (f"{s}_{body}", offset, radius)
    for s in ("left", "right")
    for body, offset, radius in (
        ("shoulder_yaw_link", (0.008, 0.0, -0.06), 0.035),
        ("elbow_link", (0.05, 0.0, 0.0), 0.035),
    )
)
# Thighs vs torso: in the S2 place's squat (hip pitch at its -2.53 rad limit) the front inner edge of a thigh met the
# torso mesh's bottom (MuJoCo: 3-15 mm deep, at (0.035, -+0.037, -0.005) and (0.035, -+0.016, -0.042) in the hip yaw
# link's frame, left / right), points inside TORSO_BOX; small spheres there keep out of the box (standing, they are
# 0.1 m below it).
THIGH_TORSO_KEEP_OUT = tuple(
    (f"{s}_hip_yaw_link", (0.035, _side(s, y), z), 0.005)
    for s in ("left", "right")
    for y, z in ((-0.037, -0.005), (-0.016, -0.042))
)


SELF_MARGIN = 0.015  # added to each sphere pair's contact distance: the spheres only approximate the meshes [m]


def self_collision_terms(body_pose, legs: bool = True, wrist_thighs: bool = False, thigh_torso: bool = False) -> list:
    """Scaled separations (>= 0 when apart) of :data:`SELF_SPHERE_PAIRS` (with ``legs``, of
    :data:`LEG_SPHERE_PAIRS`; with ``wrist_thighs``, of :data:`WRIST_THIGH_PAIRS`) and of :data:`TORSO_KEEP_OUT` (with
    ``thigh_torso``, and :data:`THIGH_TORSO_KEEP_OUT`) from the torso box (order-8 superellipsoid in the torso frame);
    ``body_pose(name) -> (R, p)`` gives world poses."""
    out = []
    pairs = SELF_SPHERE_PAIRS + (LEG_SPHERE_PAIRS if legs else ()) + (WRIST_THIGH_PAIRS if wrist_thighs else ())
    for (ba, oa, ra), (bb, ob, rb) in pairs:
        Ra, pa = body_pose(ba)
        Rb, pb = body_pose(bb)
        d = (pa + Ra @ np.asarray(oa)) - (pb + Rb @ np.asarray(ob))
        out.append(cs.sumsqr(d) / (ra + rb + SELF_MARGIN) ** 2 - 1.0)
    Rt, pt = body_pose(TORSO_BOX[0])
    for body, offset, radius in TORSO_KEEP_OUT + (THIGH_TORSO_KEEP_OUT if thigh_torso else ()):
        R, p = body_pose(body)
        local = Rt.T @ (p + R @ np.asarray(offset) - pt)
        out.append(scaled_penetration(local, np.asarray(TORSO_BOX[1]), TORSO_BOX[2], radius, order=8))
    return out
