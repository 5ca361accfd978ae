"""PSRO: the meta-game solver on known matrix games, mixtures drawn once per game, and a tiny
`patrolrl robust` run end to end (with its resume)."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from patrolrl.cli.main import main
from patrolrl.experiments.metagame import solve_zero_sum
from patrolrl.experiments.rollout import make_episode_runner
from patrolrl.game import make_params
from patrolrl.instances import generate_instance
from patrolrl.patrollers import get_patroller
from patrolrl.patrollers.mixture import mixture_apply


def test_rock_paper_scissors():
    x, y, v = solve_zero_sum(np.array([[0, -1, 1], [1, 0, -1], [-1, 1, 0]], float))
    np.testing.assert_allclose(x, 1 / 3, atol=1e-9)
    np.testing.assert_allclose(y, 1 / 3, atol=1e-9)
    assert v == pytest.approx(0.0, abs=1e-9)


def test_a_mixed_two_by_two_game():
    # [[3, 1], [0, 2]]: the row player mixes 1/2, 1/2; the column player 1/4, 3/4; value 3/2
    x, y, v = solve_zero_sum(np.array([[3.0, 1.0], [0.0, 2.0]]))
    np.testing.assert_allclose(x, [0.5, 0.5], atol=1e-9)
    np.testing.assert_allclose(y, [0.25, 0.75], atol=1e-9)
    assert v == pytest.approx(1.5)


def test_a_saddle_point_and_a_dominated_row():
    x, y, v = solve_zero_sum(np.array([[4.0, 2.0], [1.0, 0.5]]))
    np.testing.assert_allclose(x, [1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(y, [0.0, 1.0], atol=1e-9)
    assert v == pytest.approx(2.0)


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 5), st.integers(1, 5), st.integers(0, 10_000))
def test_the_solution_guarantees_the_value_to_both_sides(rows, cols, seed):
    m = np.random.default_rng(seed).normal(size=(rows, cols))
    x, y, v = solve_zero_sum(m)
    assert x.min() >= 0 and y.min() >= 0 and x.sum() == pytest.approx(1) == y.sum()
    assert (x @ m).min() >= v - 1e-7  # the patroller gets at least v against any attacker
    assert (m @ y).max() <= v + 1e-7  # and the attacker holds every patroller to v


def test_a_mixture_draws_its_member_once_per_game():
    def member(policy, key, obs, state, params):
        return policy["vertex"]  # member i always goes to its own vertex

    apply = mixture_apply(member)
    policy = {"trees": {"vertex": jnp.array([1, 2], jnp.int32)}, "weights": jnp.array([0.25, 0.75])}
    params = make_params(generate_instance(5, 0), "MIA", horizon=20)
    n = 4000
    init, _ = make_episode_runner(apply, n, 1)
    carry = init(jax.random.key(0), 0, params)
    keys = jax.random.split(jax.random.key(1), n)
    act = jax.jit(jax.vmap(apply, in_axes=(None, 0, 0, 0, None)))
    first = np.asarray(act(policy, keys, carry.obs, carry.state, params))
    again = np.asarray(act(policy, keys[::-1], carry.obs, carry.state, params))
    np.testing.assert_array_equal(first, again)  # the member is the game's, not the step's
    assert np.mean(first == 2) == pytest.approx(0.75, abs=0.03)


@pytest.mark.slow
def test_robust_tiny_run_and_resume(tmp_path, capsys):
    out = tmp_path / "r"
    args = [
        "robust",
        "--out",
        str(out),
        "--vertices",
        "5",
        "--rounds",
        "1",
        "--steps-per-round",
        "2048",
        "--attacker-steps",
        "512",
        "--episodes",
        "20",
        "--quick",
        "--no-progress",
        "--watchdog",
        "0",
    ]
    assert main([*args, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert [r["round"] for r in result["rounds"]] == [0, 1]
    lines = (out / "robust.csv").read_text().splitlines()
    assert lines[0].startswith("round,patrollers,attackers,meta_value,vs_best_response")
    assert len(lines) == 3
    pay = json.loads((out / "payoffs.json").read_text())
    assert pay["patrollers"] == ["P0", "P1"]
    assert pay["attackers"][-2:] == ["A1", "A2"] and len(pay["attackers"]) == 8
    assert np.asarray(pay["payoff"]).shape == (2, 8)
    assert (out / "robust.png").stat().st_size > 0
    # the final meta-strategy loads wherever a patroller is taken
    spec = get_patroller(out / "final")
    assert spec.name == "final" and spec.policy["weights"].shape == (2,)
    assert main(["evaluate", "--patroller", str(out / "final"), "--episodes", "10", "--json"]) == 0
    capsys.readouterr()
    # again without --resume: refused; with it: nothing left to do, the same rounds
    assert main(args) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([*args, "--resume", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rounds"] == result["rounds"]
