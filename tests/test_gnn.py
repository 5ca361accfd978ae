"""The graph network patroller: its observation, its invariances, training across instances,
fine-tuning, and the `generalize` command."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from support import jit_observation, jit_reset, jit_step

from patrolrl.cli.main import main
from patrolrl.errors import PatrolError
from patrolrl.game.env import make_params, step_autoreset
from patrolrl.game.graph_obs import graph_feature_names, split_graph_observation
from patrolrl.game.types import ObsConfig
from patrolrl.instances import generate_instance, make_instance
from patrolrl.instances.sets import parse_instance_set
from patrolrl.training.config import DR_DEFAULTS, TrainConfig
from patrolrl.training.games import Games, stack_instances
from patrolrl.training.graph_networks import GraphActorCritic
from patrolrl.training.ppo import env_params_for
from patrolrl.training.run import train_run

OBS = ObsConfig(layout="graph", last_capture=True, mean_idleness=True, belief=True, targets=True)
F = len(graph_feature_names(OBS))
# The recommended settings without the belief block, whose filter is most of a compile: for the
# tests of the trainer's plumbing, which the block does not take part in.
SLIM = {"belief": False}


def _played(params, moves=(3, 1, 4, 1, 5), seed=0):
    """The observation and state after a few fixed moves from a fixed reset."""
    obs, state = jit_reset(jax.random.key(seed), params)
    for i, a in enumerate(moves):
        obs, state, *_ = jit_step(jax.random.key(100 + i), state, jnp.asarray(a), params)
    return obs, state


def _relabel(inst, perm):
    """The same instance with vertex ``v`` renamed ``perm[v]``."""
    inv = np.argsort(perm)
    edges = [[perm[int(i)], perm[int(j)], w] for i, j, w in inst.edges]
    return make_instance(
        edges=edges,
        values=inst.values[inv],
        attack_times=inst.attack_times[inv],
        deadlines=inst.deadlines,
        subset=[perm[v] for v in inst.subset],
        preference=inst.preference[inv],
        name="relabelled",
    )


class _Jitted:
    """A network whose ``apply`` is jitted (one compile per observation shape)."""

    def __init__(self, net):
        self.apply = jax.jit(net.apply)


def _net_and_params(obs):
    net = GraphActorCritic(F, width=16, layers=2)
    return _Jitted(net), jax.jit(net.init)(jax.random.key(1), obs)


def test_feature_names_follow_the_blocks():
    assert graph_feature_names(ObsConfig(layout="graph"))[:3] == ("real", "current", "distance")
    assert len(graph_feature_names(ObsConfig(layout="graph"))) == 8
    assert F == 8 + 1 + 3 + 1 + 6 + 6
    assert ObsConfig(layout="graph").size(10, 6) == 10 * (8 + 10)
    with pytest.raises(PatrolError, match="layout"):
        ObsConfig(layout="tree")


@pytest.mark.slow
def test_targets_are_each_models_pick():
    from patrolrl.game.attackers import attacker_names

    cfg = ObsConfig(layout="graph", targets=True)
    inst = generate_instance(8, 2)
    params = make_params(inst, obs=cfg)
    obs, state = _played(params)
    names = graph_feature_names(cfg)
    x, _ = split_graph_observation(obs, len(names))
    idle = np.asarray(state.t - state.last)
    pos = int(state.pos)
    col = {m: x[:, names.index(f"target/{m}")] for m in attacker_names()}
    others = [v for v in range(8) if v != pos]
    assert int(np.argmax(col["MIA"])) == others[int(np.argmax(idle[others]))]
    best = int(np.argmax(inst.values))  # MVA waits while the patroller stands on it
    assert np.array_equal(col["MVA"], np.eye(8)[best] * (best != pos))
    # PA attacks by its preference; a draw of the patroller's vertex waits.
    assert np.allclose(col["PA"], np.where(np.arange(8) == pos, 0.0, inst.preference))
    with pytest.raises(PatrolError, match="graph layout"):
        ObsConfig(targets=True)
    with pytest.raises(PatrolError, match="targets"):
        TrainConfig(targets=True).validate()


def test_features_hold_the_state_in_units_of_m():
    inst = generate_instance(8, 3)
    params = make_params(inst, obs=ObsConfig(layout="graph"))
    obs, state = _played(params)
    x, w = split_graph_observation(obs, 8)
    m = inst.mean_distance
    assert np.allclose(x[:, 0], 1.0)
    assert int(np.argmax(x[:, 1])) == int(state.pos) and x[:, 1].sum() == 1
    assert np.allclose(x[:, 2], inst.dist[int(state.pos)] / m, rtol=1e-5)
    assert np.allclose(x[:, 3], (state.t - state.last) / m, rtol=1e-5)
    assert np.allclose(x[:, 4], inst.values, rtol=1e-6)
    assert np.allclose(x[:, 5], inst.attack_times / m, rtol=1e-5)
    assert np.allclose(w, inst.weights / m, rtol=1e-5)


@pytest.mark.slow
def test_features_do_not_depend_on_the_map_units():
    inst = generate_instance(9, 4)
    c = 37.5
    scaled = make_instance(
        edges=[[i, j, w * c] for i, j, w in inst.edges],
        values=inst.values,
        attack_times=inst.attack_times * c,
        deadlines=inst.deadlines * c,
        subset=inst.subset,
        preference=inst.preference,
    )
    a = _played(make_params(inst, obs=OBS))[0]
    b = _played(make_params(scaled, obs=OBS))[0]
    assert np.allclose(a, b, rtol=1e-4, atol=1e-5)


def _permuted(obs, perm, num_features):
    """A flat graph observation with vertex ``v`` renamed ``perm[v]``."""
    x, w = split_graph_observation(obs, num_features)
    inv = np.argsort(perm)
    return jnp.concatenate([x[inv].reshape(-1), w[inv][:, inv].reshape(-1)])


def test_observation_is_permutation_equivariant():
    cfg = ObsConfig(layout="graph", last_capture=True, mean_idleness=True)
    inst = generate_instance(9, 5)
    perm = np.random.default_rng(0).permutation(9)
    inv = np.argsort(perm)
    _, state = _played(make_params(inst, obs=cfg))
    state = state.replace(v_cap=jnp.asarray(int(state.pos)), captures=jnp.asarray(2))
    obs = jit_observation(state, make_params(inst, obs=cfg))
    moved = state.replace(
        pos=jnp.asarray(perm[int(state.pos)]),
        last=state.last[inv],
        avg=state.avg[inv],
        v_cap=jnp.asarray(perm[int(state.v_cap)]),
    )
    relabelled = jit_observation(moved, make_params(_relabel(inst, perm), obs=cfg))
    f = len(graph_feature_names(cfg))
    assert np.allclose(relabelled, _permuted(obs, perm, f), rtol=1e-5, atol=1e-6)


@pytest.mark.slow
def test_logits_are_permutation_equivariant():
    obs, _ = _played(make_params(generate_instance(9, 5), obs=OBS))
    perm = np.random.default_rng(1).permutation(9)
    net, variables = _net_and_params(obs)
    logits, value = net.apply(variables, obs)
    logits2, value2 = net.apply(variables, _permuted(obs, perm, F))
    assert np.allclose(np.asarray(logits2)[perm], np.asarray(logits), atol=1e-5)
    assert np.isclose(float(value), float(value2), atol=1e-5)


@pytest.mark.slow
def test_padding_changes_nothing():
    inst = generate_instance(7, 6)
    obs, _ = _played(make_params(inst, obs=OBS))
    padded, _ = _played(make_params(inst, obs=OBS, pad_to=12))
    net, variables = _net_and_params(obs)
    logits, value = net.apply(variables, obs)
    logits_p, value_p = net.apply(variables, padded)
    assert logits_p.shape == (12,)
    assert np.allclose(logits_p[:7], logits, atol=1e-5)
    assert np.all(logits_p[7:] < -1e8)
    assert np.isclose(float(value_p), float(value), atol=1e-5)


@pytest.mark.slow
def test_feature_statistics_are_per_feature_over_real_vertices():
    from patrolrl.training.normalization import ObsNormalizer

    inst = generate_instance(7, 6)
    norm = ObsNormalizer("graph", F)
    games = [
        _played(make_params(inst, obs=OBS), moves, seed)
        for seed, moves in [(0, (3, 1, 4)), (1, (2, 6, 0, 5)), (2, (1,))]
    ]
    padded = [
        _played(make_params(inst, obs=OBS, pad_to=12), moves, seed)[0]
        for seed, moves in [(0, (3, 1, 4)), (1, (2, 6, 0, 5)), (2, (1,))]
    ]
    batch = jnp.stack([o for o, _ in games])
    stats = norm.update(norm.create(batch.shape[-1]), batch)
    stats_p = norm.update(norm.create(padded[0].shape[-1]), jnp.stack(padded))
    assert stats.mean.shape == (F,)  # one entry per feature, none per vertex
    rows = np.concatenate([np.asarray(split_graph_observation(o, F)[0]) for o, _ in games])
    fresh = norm.create(1)  # the prior (count 1e-4) barely moves the batch's moments
    expect_mean = (rows.mean(0) * 21 + fresh.mean * 1e-4) / (21 + 1e-4)
    assert np.allclose(stats.mean, expect_mean, atol=1e-5)
    assert np.allclose(stats.var[1:], rows.var(0)[1:], rtol=1e-3, atol=1e-5)
    # Padding is left out of the statistics and stays zero; the edge weights are kept.
    assert np.allclose(stats_p.mean, stats.mean, atol=1e-5)
    assert np.allclose(stats_p.var, stats.var, atol=1e-5)
    z, zp = norm.normalize(stats, batch[0]), norm.normalize(stats, padded[0])
    x, w = split_graph_observation(z, F)
    xp, wp = split_graph_observation(zp, F)
    assert np.allclose(xp[:7], x, atol=1e-5) and np.all(xp[7:] == 0)
    assert np.allclose(wp[:7, :7], w) and np.allclose(w, split_graph_observation(batch[0], F)[1])
    assert np.all(x[:, 0] == 1)  # the real flag, which masks padding, is kept as it is
    # Relabelling the vertices permutes the normalized features alike.
    perm = np.random.default_rng(2).permutation(7)
    assert np.allclose(
        norm.normalize(stats, _permuted(batch[0], perm, F)), _permuted(z, perm, F), atol=1e-6
    )


def test_instance_sets():
    insts = parse_instance_set("6-7:0-1, 5|9:3, grid@2")
    assert [i.name for i in insts] == [
        "delaunay-6-seed0",
        "delaunay-6-seed1",
        "delaunay-7-seed0",
        "delaunay-7-seed1",
        "delaunay-5-seed3",
        "delaunay-9-seed3",
        "grid-seed2",
    ]
    assert len(parse_instance_set("maps")) >= 6
    for bad, msg in (
        ("", "empty"),
        ("9-5:0", "empty"),
        ("2:0", ">= 3"),
        ("x-1:0", "not a number"),
        ("grid@x", "seed"),
    ):
        with pytest.raises(PatrolError, match=msg):
            parse_instance_set(bad)


@pytest.mark.slow
def test_games_on_a_stack_play_each_instance_exactly():
    cfg = TrainConfig(policy="gnn")
    members = [generate_instance(k, s) for k, s in ((6, 0), (8, 1), (7, 2))]
    stacked = stack_instances([env_params_for(cfg, m, pad_to=8) for m in members])
    games = Games(stacked)
    assert games.multi and games.num_instances == 3
    w = stacked.attacker_weights[0]
    obs, state, idx = jax.jit(games.reset, static_argnums=1)(jax.random.key(0), 64, w)
    assert set(np.asarray(idx).tolist()) == {0, 1, 2}
    action = jnp.zeros(64, jnp.int32)
    key = jax.random.key(7)
    obs2, state2, idx2, reward, term, trunc, _ = jax.jit(games.step)(key, state, idx, action, w)
    keys = jax.random.split(jax.random.split(key)[0], 64)
    reference = jax.jit(step_autoreset)  # one compile: the instances share their shapes
    for e in range(64):
        one = env_params_for(cfg, members[int(idx[e])], pad_to=8)
        s_e = jax.tree.map(lambda x, e=e: x[e], state)
        o_ref, s_ref, r_ref, te, tr, _ = reference(keys[e], s_e, action[e], one)
        assert float(reward[e]) == float(r_ref)
        if not (te or tr):  # a game that goes on stays on its instance, exactly
            assert int(idx2[e]) == int(idx[e])
            assert np.allclose(obs2[e], o_ref, rtol=1e-6, atol=1e-6)


@pytest.mark.slow
def test_training_across_sizes_needs_the_graph_network(tmp_path):
    small = dict(num_envs=16, num_steps=8, num_minibatches=2, update_epochs=1, total_steps=256)
    cfg = TrainConfig(instances="6-8:0", **small)
    with pytest.raises(PatrolError, match="--policy gnn"):
        train_run(cfg, generate_instance(6, 0), tmp_path / "mlp", show_progress=False)
    gnn = cfg.replace(policy="gnn", **DR_DEFAULTS)
    result = train_run(gnn, generate_instance(6, 0), tmp_path / "gnn", show_progress=False)
    assert result.finished and (tmp_path / "gnn" / "policy.msgpack").exists()
    # It plays an instance of another size, and --init starts a run from it.
    from patrolrl.experiments.evaluate import evaluate
    from patrolrl.patrollers import get_patroller

    spec = get_patroller(tmp_path / "gnn")
    assert spec.observation_size is None
    cells = evaluate(spec, make_params(generate_instance(15, 9), obs=spec.obs), ["MIA"], 8, 0)
    assert cells[0].episodes == 8
    # --init: a new run's networks start as the source's.
    from patrolrl.training.policy import load_trained
    from patrolrl.training.ppo import DRSetting, make_learner
    from patrolrl.training.run import start_from

    tuned = gnn.replace(instances="", init=str(tmp_path / "gnn"))
    init, _ = make_learner(tuned, env_params_for(tuned, generate_instance(15, 9)))
    fresh = jax.jit(init)(jax.random.key(3), DRSetting.from_config(tuned))
    started = start_from(fresh, tuned)
    source = load_trained(tmp_path / "gnn").tree["params"]
    same = jax.tree.map(np.array_equal, started.train_state.params, source)
    assert all(jax.tree.leaves(same))
    differ = jax.tree.map(np.array_equal, fresh.train_state.params, source)
    assert not all(jax.tree.leaves(differ))
    mlp = TrainConfig(**small, init=str(tmp_path / "gnn"))
    with pytest.raises(PatrolError, match="--init"):
        train_run(mlp, generate_instance(6, 0), tmp_path / "bad", show_progress=False)


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["gnn", "mlp"])
def test_a_jitted_update_compiles_once(policy):
    """The learner an update returns has the types of the one it took (a weakly typed count
    of the feature statistics once made every graph-network run compile its update twice)."""
    from patrolrl.training.ppo import DRSetting, make_learner

    small = dict(num_envs=8, num_steps=4, num_minibatches=2, update_epochs=1)
    cfg = TrainConfig(policy=policy, **small, **{**DR_DEFAULTS, **SLIM})
    init, update = make_learner(cfg, env_params_for(cfg, generate_instance(6, 0)))
    dr = DRSetting.from_config(cfg)
    learner = jax.jit(init)(jax.random.key(0), dr)
    fn = jax.jit(update)
    for _ in range(3):
        learner, _ = fn(learner, dr)
    assert fn._cache_size() == 1


def test_message_passing_follows_its_formula():
    """The trunk's vertex states against the module docstring's formula in plain numpy:
    ``h_v += tanh(W [h_v, mean_u k_1(w_uv) h_u, ..., mean_u k_C(w_uv) h_u] + b)``."""
    from patrolrl.training.graph_networks import KERNEL_SCALES, GraphTrunk

    inst = generate_instance(7, 3)
    obs, _ = _played(make_params(inst, obs=OBS, pad_to=9))
    x, w = split_graph_observation(obs, F)
    real = x[:, 0] > 0.5
    trunk = GraphTrunk(width=8, layers=2)
    variables = jax.jit(trunk.init)(jax.random.key(4), x, w, real)  # one program, not one an op
    h_out, _ = jax.jit(trunk.apply)(variables, x, w, real)
    p = jax.tree.map(np.asarray, variables["params"])
    xn, wn, keep = np.asarray(x), np.asarray(w), np.asarray(real, float)[:, None]
    edge = (wn > 0) & real[:, None] & real[None, :]
    deg = np.maximum(edge.sum(1, keepdims=True), 1)
    h = np.tanh(xn @ p["embed"]["kernel"] + p["embed"]["bias"]) * keep
    for layer in range(2):
        msgs = [(np.where(edge, np.exp(-wn / s), 0.0) / deg) @ h for s in KERNEL_SCALES]
        q = p[f"update_{layer}"]
        h = (h + np.tanh(np.concatenate([h, *msgs], axis=1) @ q["kernel"] + q["bias"])) * keep
    assert np.allclose(np.asarray(h_out), h, atol=1e-5)
    assert np.all(h[~real] == 0)


def test_the_messages_gradient_is_the_transposed_product():
    """The messages' hand-written gradient (the transposed kernel times the cotangent) is
    autodiff's of the plain product, on a directed graph with padding too."""
    from patrolrl.training.graph_networks import aggregate, edge_kernels

    w = jax.random.uniform(jax.random.key(0), (3, 6, 6)) * (jax.random.uniform(
        jax.random.key(1), (3, 6, 6)) > 0.4)  # fmt: skip
    real = jnp.arange(6)[None, :] < jnp.array([[6], [5], [4]])
    kernels, kernels_t = jax.jit(edge_kernels)(w, real)
    assert np.allclose(kernels_t, jnp.swapaxes(kernels, -1, -2))
    h = jax.random.normal(jax.random.key(2), (3, 6, 5))

    @jax.jit
    def both(kernels, kernels_t, h):  # one program: the gradients and the product
        mine = jax.grad(lambda h: jnp.sum(jnp.sin(aggregate(kernels, kernels_t, h))))(h)
        plain = jax.grad(lambda h: jnp.sum(jnp.sin(kernels @ h)))(h)
        return mine, plain, aggregate(kernels, kernels_t, h), kernels @ h

    mine, plain, product, expected = both(kernels, kernels_t, h)
    assert np.allclose(mine, plain, atol=1e-6)
    assert np.allclose(product, expected)


@pytest.mark.slow
def test_accumulated_gradients_train_as_one_pass():
    """A minibatch's gradient accumulated over parts (``grad_chunk``) trains as one pass
    over it does, up to rounding."""
    from patrolrl.training.ppo import DRSetting, gradient_chunks, make_learner

    small = dict(num_envs=8, num_steps=4, num_minibatches=2, update_epochs=2, lr=1e-3)
    params = {}
    for chunk in (16, 4):
        cfg = TrainConfig(policy="gnn", grad_chunk=chunk, **small, **{**DR_DEFAULTS, **SLIM})
        assert gradient_chunks(cfg, 6) == 16 // chunk
        init, update = make_learner(cfg, env_params_for(cfg, generate_instance(6, 0)))
        dr = DRSetting.from_config(cfg)
        learner, metrics = jax.jit(update)(jax.jit(init)(jax.random.key(0), dr), dr)
        params[chunk] = (learner.train_state.params, metrics["loss"])
    (one, loss_one), (parts, loss_parts) = params[16], params[4]
    assert np.isclose(loss_one, loss_parts, rtol=1e-4)
    close = jax.tree.map(lambda a, b: np.allclose(a, b, atol=1e-5), one, parts)
    assert all(jax.tree.leaves(close))


def test_gradient_chunks_are_picked_for_the_graph_network_on_a_cpu():
    from patrolrl.training.ppo import gradient_chunks

    gnn = TrainConfig(policy="gnn")  # minibatches of 4,096 samples
    assert gradient_chunks(gnn, 10) == 16  # 256 samples: about 800 / sqrt(10)
    assert gradient_chunks(gnn, 200) == 64  # 64 samples
    assert gradient_chunks(TrainConfig(), 10) == 1
    assert gradient_chunks(gnn.replace(grad_chunk=1024), 10) == 4
    with pytest.raises(PatrolError, match="grad_chunk"):
        gnn.replace(grad_chunk=3).validate()


def test_the_actor_head_is_a_dense_layer_over_the_vertex_and_the_graph_state():
    from flax import linen as nn

    from patrolrl.training.graph_networks import VertexGraphDense

    h = jax.random.normal(jax.random.key(0), (3, 7, 4))
    g = jax.random.normal(jax.random.key(1), (3, 5))
    head = VertexGraphDense(6)
    variables = jax.jit(head.init)(jax.random.key(2), h, g)
    both = jnp.concatenate([h, jnp.broadcast_to(g[:, None, :], (3, 7, 5))], axis=-1)
    expected = nn.Dense(6).apply(variables, both)  # the same parameters, as a plain Dense
    assert np.allclose(head.apply(variables, h, g), expected, atol=1e-5)


@pytest.mark.slow
def test_graph_networks_saved_before_normalization_play_as_they_were(tmp_path):
    small = dict(num_envs=16, num_steps=8, num_minibatches=2, update_epochs=1, total_steps=256)
    old = TrainConfig(policy="gnn", graph_norm=False, gnn_ego=False, **small, **DR_DEFAULTS)
    train_run(old, generate_instance(6, 0), tmp_path / "old", show_progress=False)
    path = tmp_path / "old" / "config.json"
    saved = json.loads(path.read_text())
    for key in ("graph_norm", "gnn_ego"):  # a run written before these settings existed
        del saved["config"][key]
    path.write_text(json.dumps(saved))
    from patrolrl.experiments.evaluate import evaluate
    from patrolrl.patrollers import get_patroller
    from patrolrl.training.policy import load_trained, read_run

    config, _ = read_run(tmp_path / "old")
    assert not config.graph_norm and not config.gnn_ego and not config.normalizes_obs
    assert load_trained(tmp_path / "old").tree["obs_stats"].mean.shape == (1,)
    spec = get_patroller(tmp_path / "old")
    cells = evaluate(spec, make_params(generate_instance(9, 2), obs=spec.obs), ["MVA"], 4, 0)
    assert cells[0].episodes == 4
    # A new graph network keeps statistics per feature, and an old one cannot start it.
    new = old.replace(graph_norm=True, gnn_ego=True)
    train_run(new, generate_instance(6, 0), tmp_path / "new", show_progress=False)
    stats = load_trained(tmp_path / "new").tree["obs_stats"]
    blocks = ObsConfig(layout="graph", last_capture=True, belief=True)
    assert stats.mean.shape == (len(graph_feature_names(blocks)),)
    with pytest.raises(PatrolError, match="--init"):
        bad = new.replace(init=str(tmp_path / "old"))
        train_run(bad, generate_instance(6, 0), tmp_path / "bad", show_progress=False)


@pytest.mark.slow
def test_generalize_cli(tmp_path, capsys):
    out = tmp_path / "gen"
    args = [
        "generalize", "--train", "6:0-1", "--test", "6:5,9:5", "--steps", "512",
        "--episodes", "8", "--quick", "--out", str(out), "--no-progress", "--json",
    ]  # fmt: skip
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert [e["vertices"] for e in summary["instances"]] == [6, 9]
    assert all(not np.isnan(e["mlp_mean"]) for e in summary["instances"])
    for name in ("generalize.csv", "generalize.md", "generalize.png", "run.json"):
        assert (out / name).stat().st_size > 0
    rows = (out / "generalize.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 3 * 6  # two instances, three patrollers, six attackers
    # Running it again trains and evaluates nothing.
    before = {p: p.stat().st_mtime for p in (out / "cells").iterdir()}
    assert main(args) == 0
    assert before == {p: p.stat().st_mtime for p in (out / "cells").iterdir()}
    assert main(["generalize", "--train", "6:0", "--test", "1:0", "--out", str(out)]) == 2
    assert "sizes must be >= 3" in capsys.readouterr().err


@pytest.mark.slow
def test_generalize_takes_the_graph_networks_settings(tmp_path, capsys):
    from patrolrl.training.config_files import load_config_file

    settings = tmp_path / "wide.json"
    settings.write_text(json.dumps({"gnn_width": 8, "gnn_layers": 1, "seed": 5}))
    out = tmp_path / "gen"
    args = [
        "generalize", "--train", "6:0", "--test", "6:5", "--mlp-max-vertices", "0",
        "--steps", "256", "--episodes", "4", "--quick", "--out", str(out), "--no-progress",
    ]  # fmt: skip
    assert main([*args, "--config", str(settings)]) == 0
    run = out / "runs" / "gnn" / "config.json"
    trained = json.loads(run.read_text())["config"]
    # The file's network settings; the command's own seed.
    assert (trained["gnn_width"], trained["gnn_layers"], trained["seed"]) == (8, 1, 0)
    assert load_config_file(run) == trained  # a run's config.json is a settings file
    settings.write_text(json.dumps({"gnn_widht": 8}))
    assert main([*args, "--config", str(settings)]) == 2
    assert "--config: unknown setting 'gnn_widht'" in capsys.readouterr().err


@pytest.mark.slow
def test_the_pretrained_patroller_plays_any_map_and_fine_tunes(tmp_path, capsys):
    from patrolrl.patrollers.pretrained import pretrained_dir

    assert (pretrained_dir() / "policy.msgpack").stat().st_size < 4 * 2**20  # a few MB at most
    assert (pretrained_dir() / "PROVENANCE.md").exists()
    args = ["evaluate", "--patroller", "pretrained", "--instance", "grid", "--episodes", "4"]
    assert main([*args, "--json"]) == 0
    cells = json.loads(capsys.readouterr().out)
    assert [c["attacker"] for c in cells] == ["MIA", "AIA", "MISA", "SIA", "MVA", "PA"]
    assert main([*args[:-4], "--vertices", "30", "--episodes", "4"]) == 0  # another size
    config = tmp_path / "small.json"
    config.write_text(json.dumps({"num_envs": 16, "num_steps": 8, "num_minibatches": 2}))
    run = tmp_path / "tuned"
    tune = ["train", "--init", "pretrained", "--instance", "grid", "--config", str(config)]
    assert main([*tune, "--steps", "128", "--out", str(run)]) == 0
    tuned = json.loads((run / "config.json").read_text())["config"]
    # The run adopted the shipped patroller's network and observation settings.
    assert (tuned["init"], tuned["policy"], tuned["targets"]) == ("pretrained", "gnn", True)
    bad = ["train", "--init", str(tmp_path / "nowhere"), "--vertices", "6", "--steps", "128"]
    assert main([*bad, "--out", str(tmp_path / "bad")]) == 2
    assert "--init" in capsys.readouterr().err
    no_targets = [*tune, "--no-targets", "--steps", "128", "--out", str(tmp_path / "plain")]
    assert main(no_targets) == 2  # a flag that contradicts the shipped patroller's settings
    assert "targets=True" in capsys.readouterr().err


def test_sets_pad_the_deadlines_and_refuse_clashes(tmp_path):
    from patrolrl.training.run import training_params

    base = generate_instance(6, 0)

    def variant(name, deadlines, values):
        inst = make_instance(
            edges=base.edges,
            values=values,
            attack_times=base.attack_times,
            deadlines=deadlines,
            subset=base.subset,
            preference=base.preference,
            name=name,
        )
        return inst.save(tmp_path / f"{name}-{len(deadlines)}.json")

    three = variant("three", [100.0, 150.0, 200.0], base.values)
    params = training_params(TrainConfig(policy="gnn", instances=f"7:0,{three}"), base)
    assert params.deadlines.shape == (2, 4)
    assert np.asarray(params.num_deadlines).tolist() == [4, 3]
    other = variant("three", [100.0, 150.0], base.values * 1.1)
    with pytest.raises(PatrolError, match="two different instances are named three"):
        parse_instance_set(f"{three},{other}")
    with pytest.raises(PatrolError, match="more than"):
        parse_instance_set("10:0-99999999999")
