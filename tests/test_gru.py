"""The recurrent policy: its memory resets at each game's start, minibatches are whole
sequences, and training, evaluation and the Gymnasium policy carry the memory."""

from __future__ import annotations

import json
from types import SimpleNamespace

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from patrolrl.cli.main import main
from patrolrl.patrollers import get_patroller
from patrolrl.patrollers.learned import RecurrentPolicy, load_policy, memory_size
from patrolrl.training.networks import GRUActorCritic, unroll
from patrolrl.training.ppo import run_epochs

K, OBS, MEM = 4, 6, 8


@pytest.fixture(scope="module")
def net_and_params():
    net = GRUActorCritic(K, (16, 8), "tanh", MEM)
    params = jax.jit(net.init)(jax.random.key(0), jnp.zeros(MEM), jnp.zeros(OBS), jnp.asarray(True))
    return net, params


@pytest.mark.slow
def test_start_resets_the_memory(net_and_params):
    net, params = net_and_params
    obs = jax.random.normal(jax.random.key(1), (OBS,))
    old = jax.random.normal(jax.random.key(2), (MEM,))
    fresh = net.apply(params, jnp.zeros(MEM), obs, jnp.asarray(False))
    reset = net.apply(params, old, obs, jnp.asarray(True))
    carried = net.apply(params, old, obs, jnp.asarray(False))
    for a, b in zip(fresh, reset, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.allclose(carried[1], fresh[1])  # without a start it remembers


def test_a_game_boundary_inside_a_sequence_forgets_the_game_before(net_and_params):
    net, params = net_and_params
    t, b = 7, 3
    obs = jax.random.normal(jax.random.key(3), (t, b, OBS))
    start = jnp.zeros((t, b), bool).at[0].set(True).at[4, 1].set(True)  # env 1: new game at 4
    run = jax.jit(unroll, static_argnums=0)
    memory, logits, values = run(net, params, jnp.zeros((b, MEM)), obs, start)
    tail_mem, tail_logits, _ = run(
        net, params, jnp.zeros((1, MEM)), obs[4:, 1:2], jnp.zeros((3, 1), bool)
    )
    np.testing.assert_allclose(memory[1], tail_mem[0], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(logits[4:, 1], tail_logits[:, 0], rtol=1e-5, atol=1e-6)
    assert values.shape == (t, b) and logits.shape == (t, b, K)


def test_unroll_is_the_network_called_step_by_step(net_and_params):
    """The update's fast unroll (the layers without memory outside the scan) gives the
    rollout's outputs, one ``net.apply`` per step, and the same parameter gradients."""
    net, params = net_and_params

    @jax.jit
    def perturbed(params):  # biases off zero, so that each one counts
        leaves, tree = jax.tree.flatten(params)
        keys = jax.random.split(jax.random.key(6), len(leaves))
        noise = [0.3 * jax.random.normal(k, x.shape) for x, k in zip(leaves, keys, strict=True)]
        return tree.unflatten([x + n for x, n in zip(leaves, noise, strict=True)])

    params = perturbed(params)
    t, b = 6, 3
    obs = jax.random.normal(jax.random.key(4), (t, b, OBS))
    start = jnp.zeros((t, b), bool).at[0, 0].set(True).at[3, 2].set(True)
    mask = jnp.array([True, False, True, True])
    memory0 = jax.random.normal(jax.random.key(5), (b, MEM))

    def stepwise(p):
        memory, logits, values = memory0, [], []
        for i in range(t):
            memory, lg, v = net.apply(p, memory, obs[i], start[i], mask)
            logits.append(lg)
            values.append(v)
        return memory, jnp.stack(logits), jnp.stack(values)

    def loss(outputs):
        memory, logits, values = outputs
        picked = jax.nn.log_softmax(logits)[..., 2]
        return jnp.sum(picked * jnp.arange(t)[:, None]) + jnp.sum(values**2) + jnp.sum(memory)

    def both(p):  # one program (each primitive run eagerly would compile one of its own)
        fast = unroll(net, p, memory0, obs, start, mask)
        g_fast = jax.grad(lambda q: loss(unroll(net, q, memory0, obs, start, mask)))(p)
        return fast, stepwise(p), g_fast, jax.grad(lambda q: loss(stepwise(q)))(p)

    fast, slow, g_fast, g_step = jax.jit(both)(params)
    for a, e in zip(fast, slow, strict=True):
        np.testing.assert_allclose(a, e, rtol=1e-5, atol=1e-6)
    assert np.all(np.asarray(fast[1])[..., 1] == -1e9)  # the masked action
    assert jax.tree.structure(g_fast) == jax.tree.structure(g_step)
    for a, e in zip(jax.tree.leaves(g_fast), jax.tree.leaves(g_step), strict=True):
        np.testing.assert_allclose(a, e, rtol=1e-4, atol=1e-6)


def test_minibatches_are_whole_sequences():
    t, n = 5, 8
    x = 100 * jnp.arange(n)[None, :] + jnp.arange(t)[:, None]  # x[t, env] = 100 env + t
    seen = []

    def loss_fn(params, mb):
        seen.append(mb["x"].shape)
        cols = mb["x"] - mb["x"][0][None]  # every column runs 0, 1, ..., T-1 from its start
        ok = jnp.all(cols == jnp.arange(t)[:, None]) & jnp.all(mb["x"][0] % 100 == 0)
        return jnp.sum(params["w"] ** 2), {"ok": ok.astype(jnp.float32)}

    import optax
    from flax.training.train_state import TrainState

    ts = TrainState.create(apply_fn=None, params={"w": jnp.ones(2)}, tx=optax.sgd(0.1))
    cfg = SimpleNamespace(update_epochs=3, num_minibatches=4)
    _, _, aux = run_epochs(ts, {"x": x}, loss_fn, jax.random.key(0), cfg, axis=1)
    assert seen[0] == (t, n // 4)
    assert float(aux["ok"].min()) == 1.0


@pytest.fixture(scope="module")
def gru_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gru")
    (tmp / "tiny.json").write_text(
        json.dumps({"num_envs": 32, "num_steps": 16, "num_minibatches": 4, "update_epochs": 2})
    )
    args = ["train", "--vertices", "5", "--attacker", "dr", "--policy", "gru", "--steps", "4096"]
    args += ["--config", str(tmp / "tiny.json"), "--out", str(tmp / "run"), "--no-progress"]
    assert main([*args, "--watchdog", "0"]) == 0
    return tmp / "run"


@pytest.mark.slow
def test_a_gru_run_trains_evaluates_and_plays_in_gymnasium(gru_run, capsys):
    capsys.readouterr()
    assert json.loads((gru_run / "config.json").read_text())["config"]["policy"] == "gru"
    spec = get_patroller(gru_run)
    assert memory_size(spec.apply) == 64
    assert main(["evaluate", "--patroller", str(gru_run), "--episodes", "20", "--json"]) == 0
    cells = json.loads(capsys.readouterr().out)
    assert len(cells) == 6 and all(c["episodes"] == 20 for c in cells)
    policy = load_policy(gru_run, seed=0)
    assert isinstance(policy, RecurrentPolicy)
    env = gym.make(
        "patrolrl/Patrol-v0",
        instance=str(gru_run / "instance.json"),
        horizon=30,
        obs=spec.obs,
        backend="auto",
    )
    obs, _ = env.reset(seed=0)
    done = False
    while not done:
        action = policy(obs)
        assert not np.allclose(policy.memory, 0.0)
        obs, _, term, trunc, _ = env.step(action)
        done = term or trunc
    env.reset(seed=1)
    policy.reset()
    assert np.allclose(policy.memory, 0.0)


@pytest.mark.slow
def test_commands_that_need_a_memoryless_patroller_say_so(gru_run, tmp_path, capsys):
    assert main(["replay", "--patroller", str(gru_run), "--out", str(tmp_path / "r.html")]) == 2
    assert "recurrent" in capsys.readouterr().err
    assert main(["exploit", str(gru_run), "--out", str(tmp_path / "x"), "--steps", "64"]) == 2
    assert "GRU" in capsys.readouterr().err


def test_bad_policy_option(tmp_path, capsys):
    args = ["train", "--vertices", "5", "--policy", "lstm", "--out", str(tmp_path / "x")]
    assert main(args) == 2
    assert "policy" in capsys.readouterr().err
