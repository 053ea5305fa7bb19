"""The trainer's environment options from Python: demo starts and the path shaping, on
``agvuav.Env`` and ``agvuav.VectorEnv``."""

import numpy as np
import pytest

import agvuav
from agvuav._agvuav import random_actions


@pytest.fixture(scope="module")
def keyboard_demo(run_cli, tmp_path_factory):
    """A 1,500-step keyboard-style demo of the small scene, recorded every step."""
    path = tmp_path_factory.mktemp("options") / "keyboard-small.ron"
    run_cli("expert", "--scene", "scenes/small.ron", "--keyboard", "--steps", "1500", "--seed", "9", "--out", str(path))
    return path


def _is_a_demo_state(obs, demo_obs):
    # The demo file keeps 4 decimals.
    return bool(np.any(np.all(np.abs(demo_obs - obs) < 1e-3, axis=1)))


def test_episodes_start_in_demo_states_for_the_share_and_the_seed_decides(keyboard_demo):
    demo_obs = agvuav.load_demo(str(keyboard_demo))["obs"]
    always = agvuav.Env("small", decision_period=20, demo_starts=str(keyboard_demo), demo_share=1.0)
    never = agvuav.Env("small", decision_period=20, demo_starts=[str(keyboard_demo)], demo_share=0.0)
    plain = agvuav.Env("small", decision_period=20)
    for e in range(8):
        obs, info = always.reset(options={"episode_seed": e})
        assert info["demo_start"] and "demo_episode_seed" in info
        assert _is_a_demo_state(obs, demo_obs), f"episode {e} does not start in a demo state"
        again, _ = always.reset(options={"episode_seed": e})
        np.testing.assert_array_equal(obs, again)
        fresh, info = never.reset(options={"episode_seed": e})
        assert not info["demo_start"]
        np.testing.assert_array_equal(fresh, plain.reset(options={"episode_seed": e})[0])
    # A demo-started episode steps on like any other, and the share can fade.
    always.reset(options={"episode_seed": 3})
    obs, reward, terminated, truncated, info = always.step(np.zeros(3, np.float32))
    assert obs.shape == always.observation_space.shape and np.isfinite(reward)
    always.set_demo_share(0.0)
    assert not always.reset(options={"episode_seed": 3})[1]["demo_start"]
    assert "demo_start" not in plain.reset(seed=1)[1]
    with pytest.raises(RuntimeError, match="no demo starts"):
        plain.set_demo_share(0.5)
    # The vector env draws the same starts for the same episode seeds.
    vector = agvuav.VectorEnv("small", num_envs=2, decision_period=20, demo_starts=str(keyboard_demo), demo_share=1.0)
    vobs, vinfo = vector.reset(seed=[5, 6])
    assert vinfo["demo_start"].all()
    for i, stream in enumerate([5, 6]):
        np.testing.assert_array_equal(vobs[i], always_reset(keyboard_demo, stream))


def always_reset(demo, stream):
    env = agvuav.Env("small", decision_period=20, demo_starts=str(demo), demo_share=1.0)
    return env.reset(seed=stream)[0]


def test_the_shaping_adds_its_term_to_the_reward_and_the_vector_adds_the_same():
    gamma = 0.995
    shaped = agvuav.Env("small", decision_period=20, shaping=2.0, gamma=gamma)
    plain = agvuav.Env("small", decision_period=20)
    actions = random_actions(4, 60)
    shaped.reset(seed=4)
    plain.reset(seed=4)
    terms = []
    for a in actions:
        o1, r1, te1, tr1, i1 = shaped.step(a)
        o2, r2, te2, tr2, i2 = plain.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == pytest.approx(r2 + i1["shaping"], abs=1e-4)
        assert i1["episode_return"] == i2["episode_return"], "the episode's return stays the paper's"
        terms.append(i1["shaping"])
        if te1 or tr1:
            break
    assert any(abs(f) > 1e-3 for f in terms), "moving changes the potential"
    assert "shaping" not in i2
    vector = agvuav.VectorEnv("small", num_envs=2, decision_period=20, shaping=2.0, gamma=gamma)
    vector.reset(seed=[4, 4])
    for a, f in zip(actions, terms):
        _, rewards, _, _, info = vector.step(np.stack([a, a]))
        np.testing.assert_allclose(info["shaping"], [f, f], atol=1e-4)


def test_bad_options_raise_clear_python_exceptions(keyboard_demo, tmp_path):
    with pytest.raises(ValueError, match="demo_share"):
        agvuav.Env("small", demo_starts=str(keyboard_demo), demo_share=1.5)
    with pytest.raises(ValueError, match="cannot|No such|not found|missing"):
        agvuav.Env("small", demo_starts=str(tmp_path / "absent.ron"))
    with pytest.raises(ValueError, match="shaping"):
        agvuav.Env("small", shaping=-1.0)
    with pytest.raises(ValueError, match="gamma"):
        agvuav.VectorEnv("small", num_envs=2, shaping=1.0, gamma=1.5)
    # A demo of another scene's layout is refused with the file named.
    with pytest.raises(ValueError, match="keyboard-small.ron"):
        agvuav.Env("warehouse-free", demo_starts=str(keyboard_demo))
