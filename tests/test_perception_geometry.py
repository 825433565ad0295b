"""Perception geometry core: lifting, intrinsics, transforms, outlier removal, ICP, surfaces, registration."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from locoman.perception import evaluation as E
from locoman.perception import geometry as G
from locoman.perception.registration import RegistrationConfig, SemanticPool, register
from locoman.perception.surfaces import ObjectSurface
from locoman.perception.synthetic import SyntheticConfig, make_trial


def _random_T(rng, scale=1.0):
    T = np.eye(4)
    T[:3, :3] = scale * Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
    T[:3, 3] = rng.uniform(-1, 1, 3)
    return T


def test_heuristic_intrinsics_follow_the_paper():
    intr = G.Intrinsics.generated_image_heuristic(1024, 768)
    assert (intr.fx, intr.fy, intr.cx, intr.cy) == (1024, 768, 512, 384)


def test_lift_and_project_round_trip():
    rng = np.random.default_rng(0)
    intr = G.Intrinsics(500.0, 480.0, 320.0, 240.0)
    uv = rng.uniform(0, 640, (50, 2))
    z = rng.uniform(0.5, 5.0, 50)
    np.testing.assert_allclose(G.project(G.lift_pixels(uv, z, intr), intr), uv, atol=1e-9)


@pytest.mark.parametrize("with_scale", [False, True])
def test_svd_recovers_transform(with_scale):
    rng = np.random.default_rng(1)
    T = _random_T(rng, scale=1.07 if with_scale else 1.0)
    src = rng.normal(size=(30, 3))
    np.testing.assert_allclose(G.rigid_transform_svd(src, G.transform(T, src), with_scale), T, atol=1e-9)
    with pytest.raises(ValueError, match="N >= 3"):
        G.rigid_transform_svd(src[:2], src[:2])


def test_outlier_removal_and_icp():
    rng = np.random.default_rng(2)
    cloud = rng.uniform(-0.2, 0.2, (2000, 3)) * [1, 1, 0.01]  # a thin plate
    noisy = np.concatenate([cloud, rng.uniform(1.0, 2.0, (20, 3))])
    kept = G.remove_outliers(noisy)
    assert np.all(kept < len(cloud)) and len(kept) > 0.95 * len(cloud)
    box = np.concatenate([rng.uniform(-0.2, 0.2, (3000, 3)) * s for s in ([1, 1, 0.02], [1, 0.02, 1], [0.02, 1, 1])])
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [0.05, -0.04, 0.08]).as_matrix()
    T[:3, 3] = [0.02, -0.01, 0.015]
    res = G.icp(box, G.transform(T, box), np.eye(4), max_distance=0.05, iterations=60)
    np.testing.assert_allclose(res.transform, T, atol=5e-3)
    assert res.fitness > 0.99


def test_surface_projection_on_scene_objects():
    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    box = env.scenario.object("box")
    surf = ObjectSurface(env.model, env.data, "box")
    centre = env.data.xpos[env.model.body("box").id] + [0, 0, box.size[2] / 2]
    pts = centre + np.array([[0.0, 0.5, 0.0], [0.01, 0.02, 0.0], [0.0, 0.0, 1.0]])
    closest, dist = surf.closest(pts)
    half = np.asarray(box.size) / 2
    np.testing.assert_allclose(closest[0], centre + [0, half[1], 0], atol=1e-9)  # outside: onto the +y face
    np.testing.assert_allclose(closest[1], centre + [0.01, 0.02, half[2]], atol=1e-9)  # inside: nearest face
    assert dist[2] == pytest.approx(1.0 - half[2])
    handle = ObjectSurface(env.model, env.data, "trolley")
    grasp = env.grasp_points_world("trolley")
    assert np.all(handle.closest(grasp)[1] == pytest.approx(env.scenario.object("trolley").handle_radius))
    with pytest.raises(KeyError, match="valid"):
        ObjectSurface(env.model, env.data, "ladder")


def test_pool_shape_errors():
    pool = SemanticPool(np.zeros((2, 3)), np.zeros((2, 4, 3)), np.zeros((2, 4)), np.ones((2, 4), bool))
    with pytest.raises(ValueError, match="at least 3"):
        register(np.zeros((10, 3)), np.zeros((10, 3)), pool)
    bad = SemanticPool(np.zeros((5, 3)), np.zeros((5, 4, 3)), np.zeros((5, 3)), np.ones((5, 4), bool))
    with pytest.raises(ValueError, match="inconsistent"):
        register(np.zeros((10, 3)), np.zeros((10, 3)), bad)
    with pytest.raises(ValueError, match="valid: .*consensus"):
        register(np.zeros((10, 3)), np.zeros((10, 3)), pool, RegistrationConfig(method="icp"))


@pytest.mark.parametrize("env_id, obj", [("G1Trolley-v0", "box"), ("G1BasketRetrieval-v0", "basket")])
@pytest.mark.parametrize("method", ["paper", "consensus"])
def test_exact_inputs_transfer_contacts_within_1cm(env_id, obj, method):
    env = gymnasium.make(env_id, width=480, height=360).unwrapped
    cfg = SyntheticConfig.exact()
    errors = []
    for seed in range(2):
        env.reset(seed=seed)
        trial = make_trial(env, obj, np.random.default_rng(seed), cfg)
        errors.append(E.contact_errors(trial, method, np.random.default_rng(seed), cfg, seed)["registration"])
    assert np.max(np.concatenate(errors)) <= 0.01


def test_geometry_aware_beats_geometry_unaware_at_35_percent_outliers():
    env = gymnasium.make("G1BasketRetrieval-v0", width=480, height=360).unwrapped
    cfg = SyntheticConfig(outlier_rate=0.35)
    errs = {m: [] for m in E.METHODS}
    for seed in range(4):
        env.reset(seed=seed)
        trial = make_trial(env, "box", np.random.default_rng(100 + seed), cfg)
        for m in E.METHODS:
            errs[m].append(E.contact_errors(trial, m, np.random.default_rng(seed), cfg, seed)["registration"])
    stats = {m: E.summarize(np.concatenate(e)) for m, e in errs.items()}
    for geometric in ("paper", "consensus"):
        assert stats[geometric]["median_cm"] < stats["semantic_top1"]["median_cm"]
        assert stats[geometric]["within_10cm_pct"] > stats["semantic_top1"]["within_10cm_pct"]
    assert stats["consensus"]["within_10cm_pct"] >= 90
