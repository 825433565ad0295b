import os

os.environ.setdefault("MUJOCO_GL", "egl")  # off-screen rendering on the CPU; must precede any GL context

import pytest  # noqa: E402

import locoman  # noqa: E402,F401  (registers the envs)
from locoman.envs.registration import ENV_IDS  # noqa: E402


@pytest.fixture(params=list(ENV_IDS))
def env_id(request) -> str:
    return request.param
