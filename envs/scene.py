"""Building a MuJoCo scene (``MjSpec``) from a :class:`~locoman.tasks.spec.Scenario`.

Every scenario object becomes one MuJoCo body named after it. Movable objects (boxes, baskets, trolleys) get a
free joint named ``<object>_joint``; geoms are named ``<object>_<part>``. The body frame of each object sits at
the centre of its footprint on its support surface (see ``tasks.spec``).
"""

from __future__ import annotations

import math
import os

import mujoco
import numpy as np

from locoman.envs import constants as c
from locoman.envs.g1_model import load_g1_spec
from locoman.envs.rotations import yaw_quat
from locoman.tasks.spec import BasketObject, BoxObject, Scenario, ShelfObject, TableObject, TrolleyObject

_BOX = mujoco.mjtGeom.mjGEOM_BOX
_CYL = mujoco.mjtGeom.mjGEOM_CYLINDER
_CAP = mujoco.mjtGeom.mjGEOM_CAPSULE
_SPHERE = mujoco.mjtGeom.mjGEOM_SPHERE
_HINGE = mujoco.mjtJoint.mjJNT_HINGE


def look_at_xyaxes(pos, target) -> np.ndarray:
    """MuJoCo camera ``xyaxes`` (camera x and y axes in the parent frame) for a camera at ``pos`` looking at
    ``target``, with the image's up direction as close to world +z as possible."""
    forward = np.asarray(target, float) - np.asarray(pos, float)
    forward /= np.linalg.norm(forward)
    x = np.cross(forward, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(x, forward)
    return np.concatenate([x, y])


def object_joint_name(name: str) -> str:
    return f"{name}_joint"


def _add_box(body, name, half, pos=(0, 0, 0), rgba=None, **kw):
    g = body.add_geom(name=name, type=_BOX, size=list(half), pos=list(pos), **kw)
    if rgba is not None:
        g.rgba = list(rgba)
    return g


def _build_box(world, o: BoxObject) -> None:
    body = world.add_body(name=o.name, pos=list(o.pos), quat=list(yaw_quat(o.yaw)))
    body.add_freejoint(name=object_joint_name(o.name))
    half = np.asarray(o.size) / 2
    _add_box(body, f"{o.name}_geom", half, (0, 0, half[2]), o.rgba, mass=o.mass, friction=[o.friction, 0.01, 1e-4])


def _build_basket(world, o: BasketObject) -> None:
    body = world.add_body(name=o.name, pos=list(o.pos), quat=list(yaw_quat(o.yaw)))
    body.add_freejoint(name=object_joint_name(o.name))
    plates = o.plates()
    density = o.mass / sum(8 * np.prod(h) for _, h in plates)
    for i, (centre, half) in enumerate(plates):
        _add_box(body, f"{o.name}_plate{i}", half, centre, o.rgba, density=density, friction=[o.friction, 0.01, 1e-4])


def _build_table(world, o: TableObject) -> None:
    body = world.add_body(name=o.name, pos=[*o.pos, 0.0], quat=list(yaw_quat(o.yaw)))
    tx, ty, tz = (s / 2 for s in o.top_size)
    _add_box(body, f"{o.name}_top", (tx, ty, tz), (0, 0, o.height - tz), o.rgba)
    leg_h = (o.height - 2 * tz) / 2
    for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        body.add_geom(
            name=f"{o.name}_leg{i}",
            type=_CYL,
            size=[o.leg_radius, leg_h, 0],
            pos=[sx * (tx - 0.05), sy * (ty - 0.05), leg_h],
            rgba=list(o.rgba),
        )


def _build_shelf(world, o: ShelfObject) -> None:
    body = world.add_body(name=o.name, pos=[*o.pos, 0.0], quat=list(yaw_quat(o.yaw)))
    dx, dy, dz = (s / 2 for s in o.size)
    b = o.board / 2
    _add_box(body, f"{o.name}_side_left", (dx, b, dz), (0, dy - b, dz), o.rgba)
    _add_box(body, f"{o.name}_side_right", (dx, b, dz), (0, -dy + b, dz), o.rgba)
    _add_box(body, f"{o.name}_back", (b, dy - 2 * b, dz), (-dx + b, 0, dz), o.rgba)
    for i in range(o.num_boards):
        z = o.size[2] - b - i * (o.size[2] - o.board) / (o.num_boards - 1) if o.num_boards > 1 else o.size[2] - b
        name = f"{o.name}_top" if i == 0 else f"{o.name}_board{i}"
        _add_box(body, name, (dx, dy - 2 * b, b), (0, 0, z), o.rgba)


def _build_trolley(world, o: TrolleyObject) -> None:
    body = world.add_body(name=o.name, pos=[*o.pos, 0.0], quat=list(yaw_quat(o.yaw)))
    body.add_freejoint(name=object_joint_name(o.name))
    px, py, pz = (s / 2 for s in o.platform_size)
    r = o.wheel_radius
    fr = [o.friction, 0.01, 1e-4]
    chassis_mass = o.mass - 4 * o.wheel_mass
    _add_box(
        body,
        f"{o.name}_platform",
        (px, py, pz),
        (0, 0, o.platform_height - pz),
        o.rgba,
        mass=0.8 * chassis_mass,
        friction=fr,
    )
    # Handle: two posts from the rear edge up to the bar.
    hx = -px - o.handle_offset
    post_bottom = o.platform_height - 2 * pz
    for side, sy in (("left", 1), ("right", -1)):
        body.add_geom(
            name=f"{o.name}_post_{side}",
            type=_CAP,
            size=[o.handle_radius, 0, 0],
            fromto=[-px + 0.01, sy * o.handle_width / 2, post_bottom, hx, sy * o.handle_width / 2, o.handle_height],
            rgba=list(o.rgba),
            mass=0.05 * chassis_mass,
        )
    body.add_geom(
        name=f"{o.name}_handle",
        type=_CAP,
        size=[o.handle_radius, 0, 0],
        fromto=[hx, o.handle_width / 2, o.handle_height, hx, -o.handle_width / 2, o.handle_height],
        rgba=[0.1, 0.1, 0.1, 1],
        mass=0.1 * chassis_mass,
        friction=[1.2, 0.02, 0.001],
    )
    # Wheels: spheres for contact (robust rolling), cylinders for looks; each spins about its own hinge only.
    for name, x, y, caster in o.wheels():
        parent = body
        wheel_pos = [x, y, r]
        if caster:  # a caster fork swivelling about a vertical axis; the wheel trails behind it
            parent = body.add_body(name=f"{o.name}_{name}_caster", pos=[x + o.caster_trail, y, r])
            parent.add_joint(name=f"{o.name}_{name}_swivel", type=_HINGE, axis=[0, 0, 1], damping=0.002, armature=1e-4)
            parent.add_geom(
                name=f"{o.name}_{name}_fork",
                type=_BOX,
                size=[0.01, 0.01, (post_bottom - r) / 2],
                pos=[0, 0, (post_bottom - r) / 2],
                rgba=[0.5, 0.5, 0.5, 1],
                contype=0,
                conaffinity=0,
                mass=0.02,
            )
            wheel_pos = [-o.caster_trail, 0, 0]
        wheel = parent.add_body(name=f"{o.name}_{name}_wheel", pos=wheel_pos)
        wheel.add_joint(name=f"{o.name}_{name}_spin", type=_HINGE, axis=[0, 1, 0], damping=0.002, armature=1e-4)
        wheel.add_geom(
            name=f"{o.name}_{name}_tyre",
            type=_SPHERE,
            size=[r, 0, 0],
            rgba=[0.05, 0.05, 0.05, 0],
            mass=o.wheel_mass,
            friction=[1.0, 0.01, 1e-4],
            condim=3,
        )
        wheel.add_geom(
            name=f"{o.name}_{name}_rim",
            type=_CYL,
            size=[r, o.wheel_width / 2, 0],
            quat=[math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0],
            rgba=[0.1, 0.1, 0.1, 1],
            contype=0,
            conaffinity=0,
            mass=1e-3,
        )


_BUILDERS = {
    BoxObject: _build_box,
    BasketObject: _build_basket,
    TableObject: _build_table,
    ShelfObject: _build_shelf,
    TrolleyObject: _build_trolley,
}


def build_scene_spec(scenario: Scenario, mjcf: str | os.PathLike | None = None) -> mujoco.MjSpec:
    """The full scene: the G1 (see ``envs.g1_model``), a floor, lights, the scenario's objects and two cameras
    (``constants.TRACK_CAMERA``: third person, following the robot's centre of mass; ``SCENE_CAMERA``: fixed,
    looking at the objects, the paper's R_s / D_s camera)."""
    spec = load_g1_spec(mjcf)
    spec.modelname = f"g1_{scenario.name}"
    spec.option.timestep = c.SIM_DT
    # Elliptic friction cones with a high frictional-to-normal impedance ratio, MuJoCo's setting for grasping:
    # with the default pyramidal cones a light body (a hand) held by friction creeps along the surface (a 0.3 kg
    # sphere pressed with 30 N, pushed with 10 N along a wall with friction 1.2: 8 cm in 2 s, 4 mm here).
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = c.IMPRATIO
    spec.option.noslip_iterations = c.NOSLIP_ITERATIONS  # no creep of a held box (constants.NOSLIP_ITERATIONS)
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    spec.visual.map.znear = 0.01
    spec.visual.map.zfar = 30.0
    spec.visual.headlight.diffuse = [0.6, 0.6, 0.6]
    spec.visual.headlight.ambient = [0.25, 0.25, 0.25]
    spec.stat.extent = 3.0
    spec.stat.center = [1.0, 0.0, 0.6]

    spec.add_texture(
        name="skybox",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.3, 0.5, 0.7],
        rgb2=[0, 0, 0],
        width=512,
        height=3072,
    )
    spec.add_texture(
        name="groundplane",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.2, 0.3, 0.4],
        rgb2=[0.1, 0.2, 0.3],
        mark=mujoco.mjtMark.mjMARK_EDGE,
        markrgb=[0.8, 0.8, 0.8],
        width=300,
        height=300,
    )
    mat = spec.add_material(name="groundplane", texrepeat=[5, 5], texuniform=True, reflectance=0.1)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "groundplane"

    world = spec.worldbody
    world.add_geom(name=c.FLOOR_GEOM, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], material="groundplane")
    world.add_light(
        name="sun",
        pos=[1, -1, 4],
        dir=[-0.2, 0.3, -1],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        diffuse=[0.6, 0.6, 0.6],
        castshadow=True,
    )

    for obj in scenario.objects:
        _BUILDERS[type(obj)](world, obj)

    pelvis = spec.body(c.PELVIS_BODY)
    track_offset = np.array([-1.6, -2.2, 0.6])
    pelvis.add_camera(
        name=c.TRACK_CAMERA,
        pos=list(track_offset),
        xyaxes=list(look_at_xyaxes(track_offset, [0, 0, -0.1])),
        mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
        fovy=50.0,
    )
    world.add_camera(
        name=c.SCENE_CAMERA,
        pos=list(scenario.scene_camera_pos),
        xyaxes=list(look_at_xyaxes(scenario.scene_camera_pos, scenario.scene_camera_target)),
        fovy=scenario.scene_camera_fovy,
    )
    return spec
