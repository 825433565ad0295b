"""The G1 model: found offline, 29 joints in actuator order, constants consistent with the MJCF, clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from locoman.envs import constants as c
from locoman.envs.g1_model import (
    G1_MJCF_ENV_VAR,
    G1ModelNotFoundError,
    damping_ratios,
    g1_mjcf_path,
    load_g1_spec,
)


def test_menagerie_g1_loads_offline():
    path = g1_mjcf_path()
    assert path.name == "g1.xml" and path.is_file()
    model = load_g1_spec().compile()
    assert (model.nq, model.nv, model.nu) == (36, 35, 29)
    assert sum(model.body_mass) == pytest.approx(33.34, abs=0.01)
    assert [model.actuator(i).name for i in range(model.nu)] == list(c.JOINT_NAMES)
    for site in (*c.FOOT_SITES, *c.HAND_SITES):
        assert model.site(site).id >= 0


def test_constants_match_the_mjcf():
    model = load_g1_spec().compile()
    key = model.key("stand").id
    np.testing.assert_allclose(model.key_qpos[key][7:], c.STAND_JOINT_POS)
    assert model.key_qpos[key][2] == pytest.approx(c.STAND_BASE_HEIGHT)
    assert c.KP.shape == c.KD.shape == (29,) and np.all(c.KP > 0) and np.all(c.KD > 0)
    limits = np.array([model.jnt_actfrcrange[model.joint(j).id, 1] for j in c.JOINT_NAMES])
    assert np.all(limits > 0)


def test_damping_ratios_are_reasonable():
    """zeta = kd / (2 sqrt(kp (M_jj + armature))) at the stand pose, as documented in envs.constants."""
    zeta = damping_ratios(load_g1_spec().compile())
    assert zeta.shape == (29,)
    assert np.all(zeta > 0.25) and np.all(zeta < 1.5)


def test_override_with_missing_file_names_the_fix(monkeypatch, tmp_path):
    monkeypatch.setenv(G1_MJCF_ENV_VAR, str(tmp_path / "nope.xml"))
    with pytest.raises(G1ModelNotFoundError, match=G1_MJCF_ENV_VAR):
        g1_mjcf_path()


def test_override_with_wrong_robot_lists_expected_joints(tmp_path):
    xml = tmp_path / "robot.xml"
    xml.write_text(
        '<mujoco><worldbody><body><freejoint name="floating_base_joint"/><geom size="0.1"/></body></worldbody></mujoco>'
    )
    with pytest.raises(ValueError, match="left_hip_pitch_joint"):
        load_g1_spec(xml)


def test_override_with_a_copy_of_the_g1_works(monkeypatch):
    monkeypatch.setenv(G1_MJCF_ENV_VAR, str(g1_mjcf_path()))
    assert load_g1_spec().compile().nu == 29
