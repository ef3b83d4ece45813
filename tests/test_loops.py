"""The compiled episode loop (trials.loops.run_episodes): its exact evaluation shortcut."""

import numpy as np
import pytest

from trials.config import TrialConfig
from trials.plan import plan_trial
from trials.trial import make_hasher, make_tile_coder


def _trained_mountain_car_agent(epsilon: float):
    from agents.sarsa import SarsaAgent
    from envs import dynamics
    from envs.dynamics import MOUNTAIN_CAR
    from trials.loops import run_episodes

    plan = plan_trial(TrialConfig(hashing="tug_of_war", m=300, epsilon=epsilon))
    coder = make_tile_coder(plan)
    agent = SarsaAgent(
        3,
        make_hasher(plan),
        coder.tilings,
        seed=1,
        alpha=0.1,
        gamma=1.0,
        lambda_=0.9,
        epsilon=epsilon,
        n_state_features=coder.n_features,
    )
    starts = np.tile(np.asarray(dynamics.MOUNTAIN_CAR_START, dtype=np.float64), (40, 1))

    def run(n: int):
        r, ln = np.zeros(n), np.zeros(n, dtype=np.int64)
        ran, steps, copied = run_episodes(
            MOUNTAIN_CAR, False, starts[:n], 5000, -1, agent.state, agent.tables, coder.kernel_args, agent.rng, r, ln
        )
        return r[:ran], ln[:ran], steps, copied

    run(40)  # train
    agent.set_learning(False)
    return agent, run


@pytest.mark.parametrize("epsilon", [0.0, 0.05])
def test_evaluation_shortcut_equals_running_every_episode(epsilon):
    """Frozen weights, epsilon = 0, a fixed start: 30 evaluation episodes in one call (the shortcut may copy
    the first) equal 30 calls of one episode each (which cannot copy), return for return and step for step."""
    agent, run = _trained_mountain_car_agent(epsilon)
    rng_before = agent.rng.copy()
    together = run(30)
    agent.rng[:] = rng_before
    one_by_one = [run(1) for _ in range(30)]
    np.testing.assert_array_equal(together[0], np.concatenate([o[0] for o in one_by_one]))
    np.testing.assert_array_equal(together[1], np.concatenate([o[1] for o in one_by_one]))
    assert together[2] == sum(o[2] for o in one_by_one)
    assert all(o[3] == 0 for o in one_by_one)
    if epsilon == 0.0:
        assert together[3] > 0 and len(set(together[1].tolist())) == 1  # the shortcut was taken
    else:
        assert together[3] == 0 and len(set(together[1].tolist())) > 1  # random draws: every episode ran
