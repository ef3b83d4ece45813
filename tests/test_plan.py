"""The resolved trial (trials.plan): one table size for the plan, the memory check and the agent's arrays,
and a contract module that imports nothing heavy."""

import subprocess
import sys

import pytest

from agents.sarsa import make_agent_state
from features.hashing import Hasher
from sweep.spec import trial_memory
from trials.config import BYTES_PER_WEIGHT, ConfigError, TrialConfig
from trials.plan import plan_trial
from trials.trial import make_agent

HEAVY = ("numba", "gymnasium", "ale_py", "envs.ale", "envs.avatar", "envs.registry", "features.hashing", "agents.sarsa")


@pytest.mark.parametrize("module", ["trials.plan", "trials.config"])
def test_the_contract_modules_import_nothing_heavy(module):
    code = f"import sys, {module}; print(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert p.stdout.strip() == "", f"{module} imports {p.stdout.strip()}"


@pytest.mark.parametrize(
    "settings,weights",
    [
        (dict(m=1000), 1000 * 3),  # Mountain Car: 3 actions, a table of m each
        (dict(m=1000, layout="shared"), 1000),
        (dict(hashing="none"), 810 * 3),  # the full vector, whichever the layout
        (dict(hashing="none", layout="shared"), 810 * 3),
        (dict(m=1000, action_bias="unhashed"), 1000 * 3 + 3),  # one unhashed weight per action, after the table
        (dict(m=500, layout="shared", action_bias="unhashed"), 500 + 3),
        (dict(env_id="Acrobot-v1", m=700), 700 * 3),
    ],
)
def test_the_plan_the_memory_check_and_the_agent_agree_on_the_table(settings, weights):
    plan = plan_trial(TrialConfig(**settings))
    assert plan.table_weights == weights
    memory = trial_memory(plan)
    assert memory["hashing" if plan.hashing == "none" else "m"] == weights * BYTES_PER_WEIGHT
    agent = make_agent(plan)
    state = agent.state
    assert {a.shape[0] for a in (state.base, state.trace, state.trace_g, state.live, state.slot)} == {weights}
    assert agent.tables.buckets.shape[0] == plan.tabulated_keys
    keys = plan.n_state_features * (plan.n_actions if plan.layout == "shared" else 1)
    assert plan.tabulated_keys == keys  # small enough to tabulate
    if plan.hashing == "none":
        assert plan.m == keys  # h(x) = x over every key


@pytest.mark.parametrize("layout,weights", [("per_action", 1000 * 18), ("shared", 1000)])
def test_an_atari_plan_sizes_the_table_the_atari_agent_allocates(layout, weights):
    plan = plan_trial(TrialConfig(env_id="ALE/Pong-v5", m=1000, layout=layout, eval_episodes=0))
    assert (plan.loop, plan.n_actions, plan.tabulated_keys, plan.table_weights) == ("atari", 18, 0, weights)
    assert trial_memory(plan)["m"] == weights * BYTES_PER_WEIGHT and trial_memory(plan)["tilings"] == 0
    # AtariAgent's table is make_agent_state's, with these arguments
    state = make_agent_state(
        plan.n_actions, Hasher(plan.hashing, plan.m, plan.hash_seed), layout=layout, alpha=0.1, gamma=1.0,
        lambda_=0.9, epsilon=0.0,
    )  # fmt: skip
    assert state.base.shape[0] == weights


def test_defaults_and_loops_are_resolved_once():
    mountain_car = plan_trial(TrialConfig())
    assert (mountain_car.tilings, mountain_car.bins, mountain_car.loop) == (10, (9, 9), "compiled")
    assert plan_trial(TrialConfig(path="generic")).loop == "generic"
    acrobot = plan_trial(TrialConfig(env_id="Acrobot-v1", tilings=12, bins=(4, 5, 6, 7)))
    assert (acrobot.tilings, acrobot.bins, acrobot.n_state_features) == (12, (4, 5, 6, 7), 12 * 4 * 5 * 6 * 7)
    assert acrobot.max_active == 12 and acrobot.dims == 4


def test_a_grid_beyond_the_hash_keys_is_refused_by_the_plan():
    with pytest.raises(ConfigError) as err:
        plan_trial(TrialConfig(bins=10**9))  # 10 x 10^18 state features: int64 would wrap round
    assert err.value.key == "bins"
