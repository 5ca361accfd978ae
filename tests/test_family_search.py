"""The worst member of the scoring family: genomes decode to members, and the search
(CMA-ES, one vmapped evaluation a generation) finds one and reports it."""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from patrolrl.cli.main import main
from patrolrl.experiments.family_search import decode, member_evaluator, worst_member
from patrolrl.game import make_params
from patrolrl.game.family import SIX, parse_member
from patrolrl.instances import generate_instance
from patrolrl.patrollers import get_patroller


def test_genomes_decode_to_members_of_the_family():
    g = jax.random.normal(jax.random.key(0), (256, 8)) * 3
    theta = np.asarray(jax.jit(jax.vmap(decode))(g))
    assert theta.shape == (256, 7)
    assert (theta[:, :2] >= 0).all() and (np.abs(theta[:, :4]) <= 3).all()
    assert set(np.unique(theta[:, 4])) <= {0.0, 1.0} and set(np.unique(theta[:, 6])) <= {0, 1}
    beta = theta[:, 5]
    finite = np.isfinite(beta)
    assert 0 < finite.mean() < 1 and (beta[finite] >= 0.5 - 1e-6).all()
    assert (beta[finite] <= 20 + 1e-4).all()
    mia = decode(jnp.array([1.0, -1, 0, 0, -1, 0, -1, 1]))
    assert tuple(float(x) for x in mia) == SIX["MIA"]


@pytest.mark.slow
def test_a_member_plays_as_its_named_model():
    """The evaluator's member games are the model's: MIA's point scores MIA's return."""
    from patrolrl.experiments.evaluate import evaluate

    inst = generate_instance(6, seed=1)
    mip = get_patroller("mip")
    (mia,) = evaluate(mip, make_params(inst, "dr"), ["MIA"], 200, 0, show_progress=False)
    # also in the game of a run whose games draw intruders of fixed priorities (a longer theta)
    for models in (None, [*SIX, "priority"]):
        params = make_params(inst, "dr", models=models)
        member = jnp.array([SIX["MIA"]])
        returns = member_evaluator(mip, params, 200)(jax.random.key(3), member)
        # Other draws, the same attacker: the two means agree within their standard errors.
        ours = np.asarray(returns)[0]
        assert abs(ours.mean() - mia.mean_return) < 4 * math.hypot(mia.stderr, ours.std() / 14)


@pytest.mark.slow
def test_the_search_reports_the_worst_member_it_found(tmp_path):
    inst = generate_instance(6, seed=1)
    found = worst_member(
        get_patroller("mip"),
        make_params(inst, "dr"),
        generations=3,
        population=4,
        episodes=8,
        final_episodes=50,
    )
    history = found["search_best_by_generation"]
    assert len(history) == 3 and all(a >= b for a, b in zip(history, history[1:], strict=False))
    assert parse_member(found["member"])  # a name the game reads back
    assert found["episodes"] == 50 and np.isfinite(found["return"]) and found["return"] >= 0


@pytest.mark.slow
def test_exploit_within_family_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "fam"
    args = ["exploit", "mip", "--vertices", "6", "--within", "family", "--out", str(out)]
    tiny = ["--generations", "2", "--population", "4", "--member-episodes", "8"]
    assert main([*args, *tiny, "--episodes", "20", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary == json.loads((out / "family.json").read_text())
    assert set(summary["six"]) == set(SIX) and summary["mean_over_six"] > 0
    assert main([*args, "--population", "2"]) == 2
    assert "--population: CMA-ES needs at least 4" in capsys.readouterr().err
