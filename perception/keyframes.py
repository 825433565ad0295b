"""Keyframes: the perception stage's output and the planner's input (contact locations L, configurations C).

A :class:`KeyframeSet` holds one :class:`Keyframe` per subtask: the retargeted G1 configuration (35-D as in
the paper: base position [m], base roll/pitch/yaw [rad] with ``R = Rz(yaw) Ry(pitch) Rx(roll)``, then the 29
joints in ``envs.constants.JOINT_NAMES`` order [rad]), the contact points per end effector in the world frame,
the desired foot positions relative to the manipulated object (its body frame), and where it came from
(``provenance``: the registration's figures, the retargeting's errors per target [m], and ``object_pose``, the
object's body frame x, y, z [m] and yaw [rad] in the scene it was perceived in, which the planner needs to move the
keyframe with its object, and ``semantic_top1_contacts``, the contacts of the geometry-unaware transfer, the paper's
naive baseline: :func:`with_contacts` swaps them in).

Files are JSON (``KeyframeSet.save`` writes atomically); :meth:`KeyframeSet.load` validates them and names what
is wrong. :data:`JSON_SCHEMA` documents the format (JSON Schema 2020-12).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from locoman.envs import constants as c
from locoman.tasks import get_scenario

SCHEMA_VERSION = 1
END_EFFECTORS = ("left_hand", "right_hand", "left_foot", "right_foot")
CONFIG_DIM = 6 + c.NUM_JOINTS  # 35

JSON_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "locoman keyframes",
    "type": "object",
    "required": ["version", "scenario", "keyframes"],
    "properties": {
        "version": {"const": SCHEMA_VERSION},
        "scenario": {"enum": ["basket_retrieval", "trolley"]},
        "keyframes": {
            "type": "array",
            "items": {
                "type": "object",
                "required": ["subtask", "robot_q", "contacts"],
                "properties": {
                    "subtask": {"type": "string"},
                    "robot_q": {"type": "array", "items": {"type": "number"}, "minItems": 35, "maxItems": 35},
                    "contacts": {
                        "type": "array",
                        "items": {
                            "type": "object",
                            "required": ["end_effector", "position", "object"],
                            "properties": {
                                "end_effector": {"enum": list(END_EFFECTORS)},
                                "position": {
                                    "type": "array",
                                    "items": {"type": "number"},
                                    "minItems": 3,
                                    "maxItems": 3,
                                },
                                "object": {"type": "string"},
                            },
                        },
                    },
                    "foot_positions_in_object": {
                        "type": "object",
                        "additionalProperties": {
                            "type": "array",
                            "items": {"type": "number"},
                            "minItems": 3,
                            "maxItems": 3,
                        },
                    },
                    "provenance": {"type": "object"},
                },
            },
        },
    },
}


class KeyframeError(ValueError):
    """A keyframe file or object is invalid; the message says where and what is expected."""


@dataclass(frozen=True)
class Contact:
    """A contact point of ``end_effector`` on ``object`` at ``position`` (world frame) [m]."""

    end_effector: str
    position: tuple[float, float, float]
    object: str


@dataclass(frozen=True)
class Keyframe:
    subtask: str
    robot_q: tuple[float, ...]
    contacts: tuple[Contact, ...]
    foot_positions_in_object: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)

    @property
    def q(self) -> np.ndarray:
        return np.asarray(self.robot_q)

    def contact(self, end_effector: str) -> Contact | None:
        return next((k for k in self.contacts if k.end_effector == end_effector), None)


@dataclass(frozen=True)
class KeyframeSet:
    scenario: str
    keyframes: tuple[Keyframe, ...]
    version: int = SCHEMA_VERSION

    def __post_init__(self):
        validate(self)

    def by_subtask(self, name: str) -> Keyframe:
        for k in self.keyframes:
            if k.subtask == name:
                return k
        raise KeyError(f"no keyframe for subtask {name!r}; keyframes: {[k.subtask for k in self.keyframes]}")

    def to_json(self) -> dict:
        return asdict(self)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the set as JSON, atomically (a temporary file renamed into place)."""
        from locoman.io import atomic_write

        def write(tmp: str) -> None:
            with open(tmp, "w") as f:
                json.dump(self.to_json(), f, indent=2)

        return atomic_write(path, write)

    @classmethod
    def from_json(cls, data: dict) -> KeyframeSet:
        if not isinstance(data, dict):
            raise KeyframeError(f"keyframes must be a JSON object, got {type(data).__name__}")
        missing = [k for k in ("version", "scenario", "keyframes") if k not in data]
        if missing:
            raise KeyframeError(f"keyframes file lacks {missing}; required: version, scenario, keyframes")
        if data["version"] != SCHEMA_VERSION:
            raise KeyframeError(f"keyframes version {data['version']!r} is not supported; expected {SCHEMA_VERSION}")
        frames = []
        for i, k in enumerate(data["keyframes"]):
            where = f"keyframes[{i}]"
            for key in ("subtask", "robot_q", "contacts"):
                if key not in k:
                    raise KeyframeError(f"{where} lacks {key!r}")
            try:
                contacts = tuple(Contact(x["end_effector"], tuple(x["position"]), x["object"]) for x in k["contacts"])
            except (KeyError, TypeError) as e:
                raise KeyframeError(f"{where}.contacts: each needs end_effector, position (3) and object ({e})") from e
            frames.append(
                Keyframe(
                    subtask=k["subtask"],
                    robot_q=tuple(k["robot_q"]),
                    contacts=contacts,
                    foot_positions_in_object={n: tuple(v) for n, v in k.get("foot_positions_in_object", {}).items()},
                    provenance=dict(k.get("provenance", {})),
                )
            )
        return cls(scenario=data["scenario"], keyframes=tuple(frames), version=data["version"])

    @classmethod
    def load(cls, path: str | os.PathLike) -> KeyframeSet:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise KeyframeError(f"keyframes file {str(path)!r} does not exist") from None
        except json.JSONDecodeError as e:
            raise KeyframeError(f"{path} is not valid JSON: {e}") from None
        return cls.from_json(data)


def validate(ks: KeyframeSet) -> None:
    """Raise :class:`KeyframeError` naming the first problem: unknown scenario or subtask, a configuration that
    is not 35 finite numbers or violates the joint limits, bad end effectors, objects or positions."""
    try:
        scenario = get_scenario(ks.scenario)
    except KeyError as e:
        raise KeyframeError(str(e.args[0])) from None
    subtasks = scenario.subtask_names
    objects = [o.name for o in scenario.objects]
    seen = set()
    for i, k in enumerate(ks.keyframes):
        where = f"keyframes[{i}] ({k.subtask!r})"
        if k.subtask not in subtasks:
            raise KeyframeError(f"{where}: unknown subtask; {scenario.name} has {list(subtasks)}")
        if k.subtask in seen:
            raise KeyframeError(f"{where}: a second keyframe for the same subtask")
        seen.add(k.subtask)
        q = np.asarray(k.robot_q, float)
        if q.shape != (CONFIG_DIM,) or not np.all(np.isfinite(q)):
            raise KeyframeError(
                f"{where}: robot_q must be {CONFIG_DIM} finite numbers (base xyz, roll pitch yaw, "
                f"29 joints), got shape {q.shape}"
            )
        lo, hi = _joint_limits()
        bad = np.flatnonzero((q[6:] < lo - 1e-6) | (q[6:] > hi + 1e-6))
        if len(bad):
            j = bad[0]
            raise KeyframeError(
                f"{where}: {c.JOINT_NAMES[j]} = {q[6 + j]:.3f} rad is outside [{lo[j]:.3f}, {hi[j]:.3f}]"
            )
        for x in k.contacts:
            if x.end_effector not in END_EFFECTORS:
                raise KeyframeError(f"{where}: unknown end effector {x.end_effector!r}; valid: {list(END_EFFECTORS)}")
            if x.object not in objects:
                raise KeyframeError(f"{where}: unknown object {x.object!r}; {scenario.name} has {objects}")
            if len(x.position) != 3 or not all(math.isfinite(v) for v in x.position):
                raise KeyframeError(f"{where}: {x.end_effector} position must be 3 finite numbers [m]")
        for foot, p in k.foot_positions_in_object.items():
            if foot not in ("left_foot", "right_foot") or len(p) != 3:
                raise KeyframeError(f"{where}: foot_positions_in_object needs left_foot/right_foot -> 3 numbers")


_LIMITS: tuple[np.ndarray, np.ndarray] | None = None


def _joint_limits() -> tuple[np.ndarray, np.ndarray]:
    global _LIMITS
    if _LIMITS is None:
        from locoman.envs.g1_model import load_g1_spec

        m = load_g1_spec().compile()
        r = np.array([m.jnt_range[m.joint(j).id] for j in c.JOINT_NAMES])
        _LIMITS = (r[:, 0], r[:, 1])
    return _LIMITS


DEFAULTS = Path(__file__).resolve().parent / "defaults"  # shipped keyframe sets, one per scenario


def default_keyframes(scenario: str) -> KeyframeSet:
    """The keyframe set shipped for ``scenario``: the pipeline's output on its own synthetic inputs (seed 0),
    regenerated by ``locoman perceive --task SCENARIO --images DIR --make-synthetic --out
    perception/defaults/SCENARIO.json``."""
    path = DEFAULTS / f"{scenario}.json"
    if not path.is_file():
        shipped = sorted(p.stem for p in DEFAULTS.glob("*.json"))
        raise KeyframeError(f"no keyframes are shipped for {scenario!r}; shipped: {shipped}")
    return KeyframeSet.load(path)


CONTACT_SOURCES = ("refined", "semantic_top1")


def with_contacts(ks: KeyframeSet, source: str) -> KeyframeSet:
    """``ks`` with the contacts of ``source`` (:data:`CONTACT_SOURCES`): ``refined``, the registration's
    (geometry-aware, the file's ``contacts``), or ``semantic_top1``, the top-1 semantic matches (geometry-unaware,
    the paper's naive baseline; the provenance's ``semantic_top1_contacts``)."""
    if source not in CONTACT_SOURCES:
        raise KeyframeError(f"unknown contact source {source!r}; valid: {list(CONTACT_SOURCES)}")
    if source == "refined":
        return ks
    frames = []
    for k in ks.keyframes:
        top1 = k.provenance.get("semantic_top1_contacts")
        if top1 is None or set(top1) != {x.end_effector for x in k.contacts}:
            raise KeyframeError(
                f"keyframe {k.subtask!r} has no semantic_top1_contacts for {[x.end_effector for x in k.contacts]} "
                "in its provenance: run `locoman perceive` again"
            )
        contacts = tuple(Contact(x.end_effector, tuple(top1[x.end_effector]), x.object) for x in k.contacts)
        frames.append(Keyframe(k.subtask, k.robot_q, contacts, k.foot_positions_in_object, k.provenance))
    return KeyframeSet(ks.scenario, tuple(frames), ks.version)
