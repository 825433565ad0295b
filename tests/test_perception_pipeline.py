"""The perception pipeline end to end on synthetic inputs rendered from the scenes, and the keyframe files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from locoman.perception.keyframes import KeyframeError, KeyframeSet
from locoman.perception.pipeline import load_observations, perceive
from locoman.perception.synthetic_inputs import write_synthetic_inputs

pytest.importorskip("mink")
pytest.importorskip("open3d")


def _pipeline_run(tmp_path_factory, task: str):
    """(inputs folder, truth, keyframes): the pipeline on its synthetic inputs of ``task`` (seed 0)."""
    folder = tmp_path_factory.mktemp(f"{task}_inputs")
    truth = write_synthetic_inputs(task, folder)
    return folder, truth, perceive(task, load_observations(folder, task), progress=False)


@pytest.fixture(scope="module")
def trolley_run(tmp_path_factory):
    return _pipeline_run(tmp_path_factory, "trolley")


def test_pipeline_recovers_contacts_and_configurations(trolley_run):
    _, truth, ks = trolley_run
    assert [k.subtask for k in ks.keyframes] == list(truth["subtasks"])
    errors = []
    for kf in ks.keyframes:
        true = truth["subtasks"][kf.subtask]["contacts"]
        for contact in kf.contacts:
            errors.append(np.linalg.norm(np.asarray(contact.position) - np.asarray(true[contact.end_effector])))
        assert {c.end_effector for c in kf.contacts} == set(true)
    errors = np.asarray(errors)
    assert np.median(errors) < 0.05 and np.mean(errors < 0.10) >= 0.75, errors
    # The retargeted configurations reach the transferred contacts.
    ik = [e for kf in ks.keyframes for e in kf.provenance["retarget_errors_m"].values()]
    assert np.median(ik) < 0.01


def test_demonstrator_stands_clear_of_the_scene(trolley_run):
    """The synthetic demonstrator's soles are outside the trolley's platform: it places the box from the side, each
    sole centre more than 3 cm beyond the platform's footprint."""
    import mujoco

    from locoman.envs import constants as c
    from locoman.envs.g1_model import load_g1_spec
    from locoman.perception.retarget import q35_to_qpos
    from locoman.tasks.scenarios import TROLLEY_PUSHING

    _, truth, _ = trolley_run
    m = load_g1_spec().compile()
    d = mujoco.MjData(m)
    d.qpos[:] = q35_to_qpos(truth["subtasks"]["box_on_trolley"]["q35"])
    mujoco.mj_kinematics(m, d)
    trolley = TROLLEY_PUSHING.object("trolley")
    half = np.asarray(trolley.platform_size[:2]) / 2
    for site in c.FOOT_SITES:
        offset = np.abs(d.site(site).xpos[:2] - np.asarray(trolley.pos)) - half
        assert offset.max() > 0.03, (site, offset)  # the sole centre more than 3 cm outside the platform


@pytest.fixture(scope="module")
def basket_run(tmp_path_factory):
    return _pipeline_run(tmp_path_factory, "basket")


def test_s1_keyframes_bow_to_the_box_on_the_floor(basket_run):
    """S1's demonstrator grasps the box on the floor near its top edges, bowed from the hips, and the pipeline's IK
    follows the human's lean: each floor keyframe reaches its contacts within 1 cm with the pelvis above 0.3 m (level,
    it squatted to 0.18 m), pitched forward and not rolled; the on-box keyframes stand on the box's top."""
    _, truth, ks = basket_run
    assert [k.subtask for k in ks.keyframes] == list(truth["subtasks"])
    errors = []
    for kf in ks.keyframes:
        true = truth["subtasks"][kf.subtask]["contacts"]
        errors += [np.linalg.norm(np.asarray(x.position) - true[x.end_effector]) for x in kf.contacts]
        assert max(kf.provenance["retarget_errors_m"].values()) < 0.01, kf.provenance["retarget_errors_m"]
    assert np.median(errors) < 0.05, errors
    for name in ("box_picked", "box_placed"):
        q = ks.by_subtask(name).robot_q
        assert q[2] > 0.3 and q[4] > 0.3 and abs(q[3]) < 0.05, (name, q[2:5])  # pelvis height [m]; pitch, roll [rad]
    for name in ("on_box", "basket_lifted"):
        assert ks.by_subtask(name).robot_q[2] > 0.9  # on the 0.22 m box


def test_shipped_s1_keyframes_are_the_pipelines_output(basket_run):
    _assert_shipped("basket_retrieval", basket_run[2])


def test_unreachable_demonstrator_is_an_error(tmp_path, monkeypatch):
    """Without the floor reach (the palms on the side faces' centres, the pelvis level) the G1 cannot place S1's box:
    an error naming the subtask, not a keyframe."""
    from locoman.perception import synthetic_inputs

    monkeypatch.setattr(synthetic_inputs, "FLOOR_REACH_TOP", 0.0)
    with pytest.raises(ValueError, match="demonstrator of basket_retrieval's 'box_placed' misses its targets"):
        write_synthetic_inputs("basket", tmp_path)


def test_keyframes_round_trip_and_validate(trolley_run, tmp_path):
    _, _, ks = trolley_run
    path = ks.save(tmp_path / "kf.json")
    again = KeyframeSet.load(path)
    assert again == ks
    data = json.loads(path.read_text())
    data["keyframes"][0]["robot_q"] = data["keyframes"][0]["robot_q"][:30]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(KeyframeError, match="35 finite numbers"):
        KeyframeSet.load(bad)
    data = json.loads(path.read_text())
    data["keyframes"][0]["subtask"] = "fly_away"
    bad.write_text(json.dumps(data))
    with pytest.raises(KeyframeError, match="unknown subtask.*box_picked"):
        KeyframeSet.load(bad)
    data = json.loads(path.read_text())
    data["keyframes"][0]["robot_q"][6 + 3] = 5.0  # left knee far outside its range
    bad.write_text(json.dumps(data))
    with pytest.raises(KeyframeError, match="left_knee_joint"):
        KeyframeSet.load(bad)
    data = json.loads(path.read_text())
    data["keyframes"][0]["contacts"][0]["end_effector"] = "tail"
    bad.write_text(json.dumps(data))
    with pytest.raises(KeyframeError, match="unknown end effector"):
        KeyframeSet.load(bad)
    with pytest.raises(KeyframeError, match="does not exist"):
        KeyframeSet.load(tmp_path / "missing.json")


def test_missing_sidecars_are_named(trolley_run, tmp_path):
    folder, _, _ = trolley_run
    import shutil

    copy = tmp_path / "inputs"
    shutil.copytree(folder, copy)
    (copy / "box_picked.depth.npy").unlink()
    with pytest.raises(FileNotFoundError, match="box_picked.depth.npy"):
        load_observations(copy, "trolley")
    with pytest.raises(FileNotFoundError, match="no subtask images"):
        load_observations(tmp_path, "trolley")
    with pytest.raises(KeyError, match="valid"):
        load_observations(copy, "kitchen")


def test_shipped_default_keyframes_are_the_pipelines_output(trolley_run):
    """``perception/defaults/trolley.json`` is what the pipeline makes of its synthetic inputs (seed 0) today."""
    _assert_shipped("trolley", trolley_run[2])


def _assert_shipped(scenario: str, ks) -> None:
    """The shipped keyframes of ``scenario`` equal ``ks``, the pipeline's output now."""
    from locoman.perception.keyframes import default_keyframes

    shipped = default_keyframes(scenario)
    assert [k.subtask for k in shipped.keyframes] == [k.subtask for k in ks.keyframes]
    for a, b in zip(shipped.keyframes, ks.keyframes, strict=True):
        np.testing.assert_allclose(a.robot_q, b.robot_q, atol=1e-6)
        np.testing.assert_allclose([c.position for c in a.contacts], [c.position for c in b.contacts], atol=1e-6)
        np.testing.assert_allclose(a.provenance["object_pose"], b.provenance["object_pose"], atol=1e-9)
