"""Distillation from specialist teachers: in each game the student imitates the specialist of
that game's attacker model, on the student's own visits (DAgger-style), with a KL loss.

Teachers are trained runs, one per model (a ``table1`` runs folder gives all six), on the
student's instance (:func:`patrolrl.training.policy.load_teachers` reads them). Each teacher
reads its own observation layout, computed from the game state, so a student with extra
observation blocks learns from teachers trained on the paper's state. The student never
sees the model: only the training signal uses it, to pick the teacher. The distillation
term applies where the student can know the model (``distill_when``):

- ``after-first-capture`` (the default): once the game has had a capture. Before it the
  patroller has seen no attack, so it cannot tell its opponent, and imitating then would
  teach the teachers' average, which is no hedge against the first attack;
- ``belief``: weighted by the belief block's posterior of the game's model (needs
  ``belief``);
- ``always``: on every step (the oracle's setting, where the student sees the model).

This follows policy distillation (Rusu et al. 2016: a KL from the teacher's distribution to
the student's on the student's own states) and the imitation gap of teacher-student
learning under partial observability (Weihs et al. 2021; Walsman et al. 2022): a privileged
teacher is imitated only where the student's information can support it, and RL on every
step fills the rest.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from patrolrl.choices import DISTILL_WHEN
from patrolrl.errors import PatrolError
from patrolrl.game.env import observation
from patrolrl.game.types import EnvParams, EnvState


@dataclass(frozen=True)
class Teachers:
    """One trained policy per attacker model (None where a model has no teacher): each a
    :class:`~patrolrl.training.policy.TrainedPolicy`, read by
    :func:`~patrolrl.training.policy.load_teachers`."""

    policies: tuple[Any, ...]

    @property
    def present(self) -> np.ndarray:
        return np.array([p is not None for p in self.policies])


def teacher_log_probs(
    teachers: Teachers, state: EnvState, env_params: EnvParams
) -> tuple[jax.Array, jax.Array]:
    """``(log-probabilities (n, K) of the teacher of each game's model, has a teacher (n,))``.

    ``state`` is a batch of ``n`` games; each teacher reads its own observation of them.
    """
    v_obs = jax.vmap(observation, in_axes=(0, None))
    n, k = state.pos.shape[0], env_params.num_vertices
    rows = []
    for p in teachers.policies:
        if p is None:
            rows.append(jnp.zeros((n, k)))
            continue
        obs = v_obs(state, env_params.replace(obs=p.env_params.obs))
        logits = p.logits(p.tree["params"], p.tree["obs_stats"], obs)
        rows.append(jax.nn.log_softmax(logits))
    stacked = jnp.stack(rows)  # (A, n, K)
    logp = jnp.take_along_axis(stacked, state.attacker[None, :, None], 0)[0]
    return logp, jnp.asarray(teachers.present)[state.attacker]


def distill_weight(
    when: str, state: EnvState, has_teacher: jax.Array, env_params: EnvParams
) -> jax.Array:
    """Per game, how much the distillation term counts at this step (0 without a teacher)."""
    if when == "always":
        w = jnp.ones(state.pos.shape[0])
    elif when == "after-first-capture":
        w = (state.captures > 0).astype(jnp.float32)
    elif when == "belief":
        from patrolrl.game.belief import model_posterior

        post = jax.vmap(model_posterior, in_axes=(0, None))(state.belief, env_params)
        w = jnp.take_along_axis(post, state.attacker[:, None], 1)[:, 0]
    else:
        raise PatrolError(f"config: distill_when must be one of {', '.join(DISTILL_WHEN)}")
    return jnp.where(has_teacher, w, 0.0)


def kl_to_teacher(teacher_logp: jax.Array, student_logp: jax.Array) -> jax.Array:
    """``KL(teacher || student)`` per sample, over the last axis."""
    p = jnp.exp(teacher_logp)
    return jnp.sum(jnp.where(p > 0, p * (teacher_logp - student_logp), 0.0), axis=-1)
