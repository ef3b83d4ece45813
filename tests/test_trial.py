"""Whole trials: compiled == generic path, learning, divergence, budgets, bad configs."""

import numpy as np
import pytest

from trials.config import ConfigError, TrialConfig, derive_seed
from trials.plan import plan_trial
from trials.trial import run_trial

CARTPOLE_BOUNDS = dict(low=(-2.4, -3.0, -0.21, -3.5), high=(2.4, 3.0, 0.21, 3.5))


@pytest.mark.parametrize(
    "env_id,extra",
    [
        ("MountainCar-v0", dict(hashing="tug_of_war", m=300, epsilon=0.05)),
        ("MountainCar-v0", dict(hashing="standard", m=600, layout="shared", traces="replacing")),
        ("Acrobot-v1", dict(hashing="tug_of_war", m=500, traces="replacing", epsilon=0.05)),
        ("Acrobot-v1", dict(hashing="none", env_kwargs={"book_or_nips": "book"})),
        ("MountainCar-v0", dict(hashing="tug_of_war", m=100, layout="shared", action_bias="unhashed")),
    ],
)
def test_compiled_and_generic_paths_give_identical_episodes(env_id, extra):
    results = {
        path: run_trial(TrialConfig(env_id=env_id, alpha=0.2, episodes=12, eval_episodes=3, seed=4, path=path, **extra))
        for path in ("compiled", "generic")
    }
    fast, slow = results["compiled"], results["generic"]
    assert fast.path == "compiled" and slow.path == "generic"
    np.testing.assert_array_equal(fast.episode_lengths, slow.episode_lengths)
    np.testing.assert_array_equal(fast.episode_returns, slow.episode_returns)
    np.testing.assert_array_equal(fast.eval_lengths, slow.eval_lengths)
    assert fast.steps == slow.steps
    assert len(set(fast.episode_lengths.tolist())) > 1  # episodes really differ from one another
    assert fast.extra == slow.extra and {"q_min", "q_max", "q_abs_max", "q_start"} <= set(fast.extra)


def test_mountain_car_learns_with_either_hashing():
    for hashing in ("tug_of_war", "standard"):
        r = run_trial(TrialConfig(hashing=hashing, m=1000, alpha=0.1, episodes=300, eval_episodes=10, seed=0))
        s = r.summary()
        assert s["outcome"] == "completed"
        assert s["train_return_last100"] > -250, (hashing, s)
        assert r.episode_returns[:20].mean() < s["train_return_last100"]


def test_acrobot_learns_with_replacing_traces():
    r = run_trial(
        TrialConfig(
            env_id="Acrobot-v1",
            hashing="tug_of_war",
            m=2000,
            alpha=0.2,
            traces="replacing",
            episodes=300,
            eval_episodes=10,
            tilings=48,
            bins=6,
            seed=0,
        )
    )
    assert r.summary()["train_return_last100"] > -300
    assert r.n_features == 62_208


def test_same_config_same_numbers_and_seeds_matter():
    c = TrialConfig(hashing="tug_of_war", m=100, alpha=0.2, episodes=30, eval_episodes=2, seed=3)
    a, b = run_trial(c), run_trial(c)
    np.testing.assert_array_equal(a.episode_lengths, b.episode_lengths)
    other = run_trial(
        TrialConfig(
            hashing="tug_of_war", m=100, alpha=0.2, episodes=30, eval_episodes=2, seed=3, hash_seed=derive_seed(99)
        )
    )
    assert not np.array_equal(a.episode_lengths, other.episode_lengths)


def test_divergence_is_an_outcome_without_nans():
    r = run_trial(TrialConfig(hashing="standard", m=20, alpha=500.0, episodes=50, eval_episodes=5))
    assert r.outcome == "diverged"
    assert r.episode_returns.size < 50 and r.diverged_episode == r.episode_returns.size
    s = r.summary()
    assert s["eval_return_mean"] is None and r.eval_returns.size == 0
    assert np.all(np.isfinite(r.episode_returns))
    assert all(v is None or not (isinstance(v, float) and np.isnan(v)) for v in s.values())


def test_step_budget_stops_training_and_drops_the_cut_episode():
    r = run_trial(TrialConfig(hashing="tug_of_war", m=200, alpha=0.1, episodes=10_000, eval_episodes=0, max_steps=5000))
    assert 5000 <= r.steps < 5000 + 5000
    assert r.episode_lengths.sum() <= r.steps
    assert r.episode_returns.size < 10_000


def test_step_budget_is_exact_and_the_same_on_both_paths():
    """The budget stops both paths at exactly max_steps, and the episode it cuts is dropped by both."""
    base = dict(hashing="tug_of_war", m=200, alpha=0.1, episodes=10_000, eval_episodes=0, max_steps=7000)
    runs = [run_trial(TrialConfig(**base, path=p)) for p in ("compiled", "generic")]
    for r in runs:
        assert r.steps == 7000
        assert 0 < r.episode_lengths.sum() < 7000
    np.testing.assert_array_equal(runs[0].episode_lengths, runs[1].episode_lengths)
    np.testing.assert_array_equal(runs[0].episode_returns, runs[1].episode_returns)


def test_generic_env_without_special_case_needs_bounds_and_then_learns():
    with pytest.raises(ConfigError, match="unbounded") as err:
        plan_trial(TrialConfig(env_id="CartPole-v1"))
    assert err.value.key == "low"
    r = run_trial(
        TrialConfig(
            env_id="CartPole-v1",
            hashing="tug_of_war",
            m=4096,
            alpha=0.1,
            gamma=0.99,
            episodes=200,
            eval_episodes=5,
            **CARTPOLE_BOUNDS,
        )
    )
    assert r.outcome == "completed" and r.path == "generic"
    assert r.episode_returns[-50:].mean() > 1.5 * r.episode_returns[:50].mean()


@pytest.mark.parametrize(
    "kwargs,key",
    [
        (dict(m=0), "m"),
        (dict(alpha=-0.1), "alpha"),
        (dict(lambda_=1.5), "lambda_"),
        (dict(hashing="murmur"), "hashing"),
        (dict(episodes=0), "episodes"),
        (dict(traces="dutch"), "traces"),
        (dict(low=(0.0,)), "high"),
    ],
)
def test_bad_configs_name_the_setting(kwargs, key):
    with pytest.raises(ConfigError) as err:
        TrialConfig(**kwargs)
    assert err.value.key == key


@pytest.mark.parametrize(
    "kwargs,key",
    [
        (dict(env_id="NoSuchEnv-v0"), "env_id"),
        (dict(env_id="Pendulum-v1"), "env_id"),  # continuous actions
        (dict(env_id="MountainCar-v0", low=(0.0,), high=(1.0,)), "low"),
        (dict(env_id="CartPole-v1", path="compiled", **CARTPOLE_BOUNDS), "path"),
        (dict(env_id="Acrobot-v1", env_kwargs={"book_or_nips": "movie"}), "env_kwargs"),
    ],
)
def test_configs_that_cannot_run_are_refused_before_work(kwargs, key):
    with pytest.raises(ConfigError) as err:
        plan_trial(TrialConfig(**kwargs))
    assert err.value.key == key


def test_derive_seed_is_deterministic_and_separates_parts():
    assert derive_seed(0, "hash") == derive_seed(0, "hash")
    assert len({derive_seed(0, "hash"), derive_seed(1, "hash"), derive_seed(0, "env"), derive_seed("0hash")}) == 4
    assert 0 <= derive_seed(2**64 - 1, "x") < 2**63


def _derive_seed_as_first_written(*parts):
    """``derive_seed`` as it was written before its speed-up, with a list of ints: the seeds of every
    sweep already run (and of the trials in the store) came from this."""
    words = []
    for p in parts:
        if isinstance(p, str):
            words.extend(p.encode("utf-8"))
            words.append(0x100)
        else:
            words.append(int(p) & 0xFFFFFFFFFFFFFFFF)
    state = np.random.SeedSequence(words).generate_state(2, np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1])) & ((1 << 63) - 1)


def test_derive_seed_gives_the_seeds_of_its_first_form_on_keys_edges_and_random_parts():
    rng = np.random.default_rng(20261223)
    cases = [(0,), (1, "hash"), (2**32 - 1,), (2**32,), (2**64 - 1, "x"), (-1, "env"), ("",), ("é|m=20",)]
    cases += [("screen|env_id=MountainCar-v0,hashing=standard,m=20,alpha=0.005,trial=3", 2013, "hash")]
    alphabet = list("abcé|=,.0123 ")
    for _ in range(2000):
        parts = []
        for _ in range(int(rng.integers(1, 5))):
            kind = rng.integers(4)
            if kind == 0:
                parts.append("".join(rng.choice(alphabet, size=int(rng.integers(0, 40)))))
            elif kind == 1:
                parts.append(int(rng.integers(0, 2**32)))
            elif kind == 2:
                parts.append(int(rng.integers(0, 2**63)) * 2 + int(rng.integers(2)))  # up to 2**64 - 1
            else:
                parts.append(-int(rng.integers(1, 2**62)))
        cases.append(tuple(parts))
    for parts in cases:
        assert derive_seed(*parts) == _derive_seed_as_first_written(*parts), parts


def test_trial_with_shortcut_equals_generic_path_that_runs_every_episode():
    c = dict(hashing="standard", m=400, alpha=0.1, epsilon=0.0, episodes=30, eval_episodes=200, seed=2)
    fast, slow = (run_trial(TrialConfig(**c, path=p)) for p in ("compiled", "generic"))
    np.testing.assert_array_equal(fast.eval_lengths, slow.eval_lengths)
    np.testing.assert_array_equal(fast.eval_returns, slow.eval_returns)
    assert fast.steps == slow.steps and fast.summary()["eval_length_mean"] == slow.summary()["eval_length_mean"]
