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
