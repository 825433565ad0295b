"""Gymnasium registration of the locoman envs (runs on ``import locoman``)."""

from __future__ import annotations

import importlib

import gymnasium

ENV_IDS = {
    "G1BasketRetrieval-v0": "locoman.envs.basket_retrieval:G1BasketRetrievalEnv",
    "G1Trolley-v0": "locoman.envs.trolley:G1TrolleyEnv",
}
# At 50 Hz: S1 60 s; S2 120 s (the planner agent's S2 takes 91-96 s: fetching the box, setting it down and walking
# round the trolley to its handle before the push).
MAX_EPISODE_STEPS = {"G1BasketRetrieval-v0": 3000, "G1Trolley-v0": 6000}


def register_envs() -> None:
    """Register every env id once (idempotent)."""
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point, max_episode_steps=MAX_EPISODE_STEPS[env_id])


def scenario_of(env_id: str):
    """The ``tasks.spec.Scenario`` of a locoman env id (its class's ``scenario``)."""
    if env_id not in ENV_IDS:
        raise ValueError(f"unknown env {env_id!r}; valid: {list(ENV_IDS)}")
    module, cls = ENV_IDS[env_id].split(":")
    return getattr(importlib.import_module(module), cls).scenario
