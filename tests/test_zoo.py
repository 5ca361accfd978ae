"""The suite of unseen attackers: at least eight, held out of every default game and run,
each playing only what the game allows."""

from __future__ import annotations

import jax
import numpy as np

from patrolrl.adversaries.zoo import ZOO, zoo
from patrolrl.experiments.evaluate import evaluate
from patrolrl.game import attacker_names, make_params, unregister_attacker
from patrolrl.game.attackers import SPEC_MODELS, registered_names
from patrolrl.instances import generate_instance
from patrolrl.patrollers import get_patroller
from patrolrl.training.config import TrainConfig


def test_the_zoo_is_held_out_of_every_default():
    names = zoo()
    try:
        assert len(names) >= 8 and len(set(names)) == len(names)
        hand_written = [n for n, (_, fn) in ZOO.items() if fn is not None]
        assert set(hand_written) <= set(registered_names())
        assert attacker_names() == list(SPEC_MODELS)  # no dr game or run draws them
        assert TrainConfig().with_models().models == SPEC_MODELS
        params = make_params(generate_instance(6, 0), "dr")
        assert params.models.names == SPEC_MODELS
        # Named, each plays: MI-P against every one of them.
        inst = generate_instance(8, 1)
        params = make_params(inst, names)
        assert params.models.names[6:] == tuple(names)
        cells = evaluate(get_patroller("mip"), params, names, 64, 0, show_progress=False)
        assert [c.attacker for c in cells] == names
        assert all(np.isfinite(c.mean_return) and c.mean_length >= 1 for c in cells)
        assert zoo() == names  # a second call registers nothing twice
    finally:
        for n in hand_written:
            unregister_attacker(n)


def test_each_hand_written_rule_picks_an_allowed_vertex():
    from patrolrl.game.attackers import AttackerView

    rng = np.random.default_rng(0)
    for _ in range(20):
        k = 7
        pos = int(rng.integers(k))
        view = AttackerView(
            np.int32(pos),
            rng.random(k) * 50,
            rng.random(k) * 20,
            1 + rng.random(k),
            rng.random(k) < 0.5,
            rng.dirichlet(np.ones(k)),
            np.ones(k, bool),
            np.float32(rng.random()),
            attack_times=20 + rng.random(k) * 10,
            dist=np.where(np.arange(k) == pos, 0.0, 5 + rng.random(k) * 30),
        )
        for name, (_, fn) in ZOO.items():
            if fn is None:
                continue
            target, ok = jax.jit(fn)(view)
            if bool(ok):
                assert int(target) != pos, name


def _random_view(rng, k=7):
    from patrolrl.game.attackers import AttackerView

    pos = int(rng.integers(k))
    return AttackerView(
        np.int32(pos),
        np.float32(rng.random(k) * 50),
        np.float32(rng.random(k) * 20),
        np.float32(1 + rng.random(k)),
        rng.random(k) < 0.5,
        np.float32(rng.dirichlet(np.ones(k))),
        np.arange(k) < k - int(rng.integers(3)),  # some padding
        np.float32(0.0),
        attack_times=np.float32(20 + rng.random(k) * 10),
        dist=np.float32(np.where(np.arange(k) == pos, 0.0, 5 + rng.random(k) * 30)),
    )


def test_the_declared_odds_of_the_random_rules_are_their_draws_frequencies():
    # Over a grid of draws fine enough that every share splits evenly (8400 draws: 0.3 of
    # them divide by any count of allowed vertices up to 10), each rule picks each vertex
    # as often as its declared odds say.
    from patrolrl.adversaries.zoo import ODDS
    from patrolrl.game.attackers import attacker_set

    before = set(registered_names())
    zoo()
    try:  # the suite registers each rule with its odds
        for name, odds in ODDS.items():
            assert attacker_set([name]).distributions[0] is odds, name
    finally:
        for name in set(registered_names()) - before:
            unregister_attacker(name)
    rng = np.random.default_rng(1)
    draws = ((np.arange(8400) + 0.5) / 8400).astype(np.float32)
    # Each rule's draws compiled once, for every view.
    rules = {
        name: jax.jit(lambda u, v, f=ZOO[name][1]: jax.vmap(lambda x: f(v._replace(draw=x)))(u))
        for name in ODDS
    }
    for _ in range(5):
        view = _random_view(rng)
        for name, odds in ODDS.items():
            target, attacks = (np.asarray(x) for x in rules[name](draws, view))
            hits = np.eye(7)[target] * attacks[:, None]
            np.testing.assert_allclose(np.mean(hits, axis=0), odds(view), atol=1e-3, err_msg=name)


def test_a_rule_without_declared_odds_is_never_shown_the_games_draw():
    # A rule that reads the draw but declares no odds: the belief's odds for it are those
    # at the draw 0, whatever the game drew (else a belief that weighs it would know when
    # it starts).
    from patrolrl.adversaries.zoo import _hesitant
    from patrolrl.game.attackers import attacker_set, register_attacker

    register_attacker("T-COIN", "MIA's target when the draw is under 1/2", held_out=True)(_hesitant)
    try:
        models = attacker_set(["T-COIN"])
        view = _random_view(np.random.default_rng(2))
        seen = [
            np.asarray(models.target_distributions(view._replace(draw=np.float32(u))))
            for u in (0.1, 0.9)
        ]
        np.testing.assert_array_equal(seen[0], seen[1])
        assert seen[0].sum() == 1.0  # at the draw 0 it starts
    finally:
        unregister_attacker("T-COIN")
