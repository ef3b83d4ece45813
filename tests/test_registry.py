"""The environment registry (envs.registry): one table of compiled environments, and its errors."""

import gymnasium as gym
import numpy as np
import pytest

from envs.errors import EnvError
from envs.registry import COMPILED, env_spec
from trials.baselines import random_agent_lengths


@pytest.mark.parametrize("env_id", sorted(COMPILED))
def test_every_compiled_entry_matches_gymnasiums_env(env_id):
    """The table's entry agrees with gymnasium's own spaces, and its start states have the env's shape."""
    entry = COMPILED[env_id]
    spec = env_spec(env_id)
    env = gym.make(env_id)
    try:
        assert spec.n_actions == env.action_space.n
        assert spec.compiled is entry and spec.env_kwargs == entry.kwargs
        env.reset(seed=0)
        starts = entry.starts(np.random.default_rng(0), 5)
        assert starts.shape == (5, len(env.unwrapped.state))
    finally:
        env.close()
    lengths = random_agent_lengths(env_id, episodes=5, max_episode_steps=200)
    assert lengths.shape == (5,) and np.all((lengths >= 1) & (lengths <= 200))


def test_errors_name_the_setting():
    with pytest.raises(EnvError) as err:
        env_spec("NoSuchEnv-v0")
    assert err.value.key == "env_id"
    with pytest.raises(EnvError) as err:
        env_spec("MountainCar-v0", {"gravity": 1.0})
    assert err.value.key == "env_kwargs"
    with pytest.raises(EnvError) as err:
        env_spec("Acrobot-v1", {"book_or_nips": "both"})
    assert err.value.key == "env_kwargs" and "book" in err.value.reason
