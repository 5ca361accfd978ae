"""The trainer's configuration: one dataclass, the paper's settings, and reading/writing it
as JSON. ``TrainConfig`` holds every setting of a training run; :data:`PAPER_SETTINGS` over its
defaults give the paper's patroller (the named presets are in
:mod:`patrolrl.training.config_files`). A run directory stores the resolved config as
``config.json``, which is enough to rerun the run.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Literal

from patrolrl.choices import (
    ACTIVATIONS,
    BELIEF_MODES,
    DISTILL_WHEN,
    DR_MODES,
    ORACLE_MODES,
    POLICIES,
    REWARD_SIGNALS,
    SCHEDULES,
    check_choice,
    split_attackers,
)
from patrolrl.errors import PatrolError

DRMode = Literal["uniform", "balanced", "adaptive", "regret", "catch"]
Schedule = Literal["linear", "exponential", "constant"]

# The settings that are lists in config.json (tuples in TrainConfig).
LIST_SETTINGS = ("hidden", "team_sizes", "teachers", "models", "attacker_weights", "dr_reference")


@dataclass(frozen=True)
class TrainConfig:
    """Settings of a PPO training run. The defaults are the recommended DR patroller
    (``patrolrl train`` at its defaults: docs/dr.md); :data:`PAPER_SETTINGS` over them give
    the paper's.

    Game: ``models`` are the attacker models the game holds (by default every registered
    model, named in ``config.json`` when the run starts: see :meth:`with_models`); the belief
    weighs them too. ``attacker`` is a model name, ``dr`` (all of ``models``) or a comma
    list; ``attacker_weights`` optionally weights them. ``dr_mode`` chooses how games draw
    their model:

    - ``uniform``: per game, with the given weights (the paper's domain randomization);
    - ``balanced``: per game, with weights adjusted so every model gets an equal share of
      the training steps (long games are drawn less often);
    - ``adaptive``: balanced, then tilted towards the models with the lowest returns;
    - ``regret``: balanced, then tilted towards the lowest *normalized* return, return ÷ a
      per-model reference: ``dr_reference`` (six numbers, e.g. the specialists' returns of
      a ``table1.csv``) or, without it, the best return seen against that model so far;
    - ``catch``: balanced, then tilted towards the model whose first attack is caught least.
      ``adaptive_temperature`` and ``adaptive_floor`` set the tilt and the floor.

    ``per_model_advantages`` normalizes advantages within each model's samples. Observation:
    ``last_capture``, ``mean_idleness`` (SPEC section 4) and ``belief`` (a model-aware Bayes
    filter over the attacker models) add blocks to the paper's state.

    Instances: ``instances`` (``train --instances``) trains across a set of instances
    (:mod:`patrolrl.instances.sets`), each game drawing its own; several sizes need the
    graph network (``policy="gnn"``). ``init`` starts from another run's policy.

    Distillation: ``teachers`` names specialist runs (or a folder of them); the student then
    also minimizes ``distill_coef`` times the KL from the teacher of each game's model,
    where ``distill_when`` says (see :mod:`patrolrl.training.distill`).
    """

    # instance and game: the attacker models of the game, in index order; () is every
    # registered model, named in config.json when it starts (with_models), ever after
    models: tuple[str, ...] = ()
    attacker: str = "dr"
    attacker_weights: tuple[float, ...] | None = None
    dr_mode: DRMode = "adaptive"
    per_model_advantages: bool = True
    advantage_floor: float = 0.0  # per model: divided by at least this x the rollout's std
    adaptive_temperature: float = 1.0
    adaptive_floor: float = 0.05
    dr_reference: tuple[float, ...] | None = None
    # > 0: games of intruders of fixed priorities (priority) draw their favourite vertex
    # tilted by exp(-T * its first-catch rate), a worst case over them (training.curriculum)
    priority_temperature: float = 0.0
    horizon: int = 1000
    capture_reward: float = 5.0
    failure_penalty: float = 0.0
    # what the learner is paid: the captures (sampled) or the belief's expected capture
    # (expected: game.belief.capture_odds); returns and evaluation count the captures
    reward_signal: str = "sampled"
    # the learner also pays idleness_cost times each transition's integral of the mean
    # idleness, and overdue_cost times that of each vertex's idleness beyond idleness_limit
    # (0: off), in units of m^2 (overdue_time: the time overdue instead, in units of m), in
    # the games of idleness_games: "all", or one model's (NONE's cannot end at an attack to
    # stop paying); returns and evaluation count the captures
    idleness_cost: float = 0.0
    idleness_limit: float = 0.0
    overdue_cost: float = 1.0
    overdue_time: bool = False
    idleness_games: str = "all"
    include_time: bool = True
    include_history: bool = True
    include_idleness: bool = True
    one_hot_history: bool = False
    last_capture: bool = True
    mean_idleness: bool = False
    belief: bool = True
    # the belief's hypotheses and block: models (the known models; A + K) or particles (a
    # bank that does not assume them, game.belief; 3K + 2), with this many family members
    belief_mode: str = "models"
    particles: int = 64
    pair_hypotheses: bool = False  # particles: also weigh every intruder of fixed priorities
    belief_switch: float = 0.0  # the belief's odds that the attacker redraws its rule at a capture
    belief_hesitation: float = 0.0  # > 0: the belief also weighs each known model, hesitant
    targets: bool = False  # graph layout (--policy gnn): each model's odds of attacking now
    oracle_model: str = "none"  # an ablation's upper bound: the actor sees the model
    critic_state: bool = False  # the critic also sees the game's hidden state (CTDE)
    instances: str = ""  # a set of instances to train across (instances.sets); "" = one
    patrollers: int = 1  # N > 1: a team (SPEC section 7), one network for every patroller
    team_sizes: tuple[int, ...] = ()  # a team across sizes (padded to patrollers, the largest)
    init: str = ""  # a run directory whose policy starts this one (fine-tuning); "" = fresh
    teachers: tuple[str, ...] = ()  # distillation from specialist teachers
    distill_coef: float = 1.0
    distill_when: str = "after-first-capture"
    # PPO
    total_steps: int = 24_000_000  # what the recommended DR patroller needs (docs/dr.md)
    num_envs: int = 256
    num_steps: int = 64
    update_epochs: int = 4
    num_minibatches: int = 4
    lr: float = 3e-4
    lr_schedule: Schedule = "linear"
    lr_decay_rate: float = 0.1  # exponential: the factor reached at the end of training
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    clip_value: bool = True
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    # samples per gradient pass: a minibatch's gradient is accumulated over passes of this
    # many samples (the same gradient, up to rounding); 0 picks it (ppo.gradient_chunks)
    grad_chunk: int = 0
    hidden: tuple[int, ...] = (200, 100)
    activation: Literal["tanh", "relu"] = "tanh"
    policy: Literal["mlp", "gru", "gnn"] = "mlp"  # gru: a GRU core; gnn: a graph network
    memory_size: int = 64  # the GRU's units (see docs/training.md for the speed)
    gnn_width: int = 32  # the graph network's units per vertex
    gnn_layers: int = 2  # its rounds of message passing
    # its messages over each vertex's edges in this many slots (large maps: K D numbers a step,
    # not K^2); 0: the K x K weights. Not a network setting: a network plays with either
    gnn_degree: int = 0
    # the graph network normalizes each feature over real vertices (with normalize_obs) and
    # reads the current vertex's state (runs saved before these settings did neither)
    graph_norm: bool = True
    gnn_ego: bool = True
    normalize_obs: bool = True
    normalize_reward: bool = True
    obs_clip: float = 10.0
    # bookkeeping
    seed: int = 0
    log_every: int = 1  # updates between logged rows (metrics are averaged over them)
    checkpoint_every_steps: int = 500_000
    extra: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------- derived
    @property
    def normalizes_obs(self) -> bool:
        """Whether the learner normalizes observations: a graph network's feature by feature
        (``graph_norm``), the others' entry by entry."""
        return self.normalize_obs and (self.policy != "gnn" or self.graph_norm)

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.num_steps

    @property
    def minibatch_size(self) -> int:
        return self.batch_size // self.num_minibatches

    @property
    def minibatch_samples(self) -> int:
        """A minibatch's samples: observations, or for a GRU whole games' sequences."""
        if self.policy == "gru":
            return self.num_envs // self.num_minibatches
        return self.minibatch_size

    @property
    def num_updates(self) -> int:
        """Updates that make at least ``total_steps`` steps: the budget rounded up to whole
        rollouts of ``num_envs x num_steps`` (``patrolrl train`` says when it rounds)."""
        return max(1, -(-self.total_steps // self.batch_size))

    def validate(self) -> TrainConfig:
        positive = "num_envs num_steps update_epochs num_minibatches horizon total_steps log_every"
        for name in positive.split():
            if getattr(self, name) < 1:
                raise PatrolError(f"config: {name} must be >= 1, got {getattr(self, name)}")
        if self.batch_size % self.num_minibatches:
            raise PatrolError(
                f"config: num_envs x num_steps ({self.batch_size}) must divide into "
                f"num_minibatches ({self.num_minibatches})"
            )
        check_choice(self.dr_mode, DR_MODES, "config: dr_mode")
        if self.patrollers < 1:
            raise PatrolError(f"config: patrollers must be >= 1, got {self.patrollers}")
        if self.patrollers > 1 and (self.policy == "gru" or self.teachers):  # not yet
            raise PatrolError(
                "config: a team (patrollers > 1) trains one MLP on the team layout or one graph "
                "network (--policy gnn), without teachers"
            )
        if self.team_sizes and (
            min(self.team_sizes) < 2 or max(self.team_sizes) != self.patrollers
        ):
            raise PatrolError(
                f"config: team_sizes {list(self.team_sizes)} must be teams of 2 or more, the "
                f"largest of them patrollers ({self.patrollers})"
            )
        if not self.adaptive_temperature >= 0 or not 0 <= self.adaptive_floor <= 1:
            raise PatrolError(
                "config: adaptive_temperature (--dr-temperature) must be >= 0 and "
                "adaptive_floor (--dr-floor) in [0, 1]"
            )
        tilt = self.priority_temperature
        flag = "config: priority_temperature (--priority-temperature)"
        if not 0 <= tilt < float("inf"):
            raise PatrolError(f"{flag} must be a number >= 0, got {tilt}")
        if tilt:
            from patrolrl.game.attackers import PRIORITY, canonical_name

            if PRIORITY not in [canonical_name(n) for n in self.named_attackers]:
                raise PatrolError(f"{flag} needs 'priority' among the attackers (e.g. dr+priority)")
            if self.instances:
                raise PatrolError(f"{flag} trains on one instance, not a set (--instances)")
        if self.dr_reference is not None:
            n = len(self.model_names)
            if len(self.dr_reference) != n or any(not r > 0 for r in self.dr_reference):
                raise PatrolError(f"config: dr_reference must be {n} numbers > 0, one per model")
        check_choice(self.distill_when, DISTILL_WHEN, "config: distill_when")
        check_choice(self.policy, POLICIES, "config: policy")
        if self.policy == "gnn" and (self.gnn_width < 1 or self.gnn_layers < 0):
            raise PatrolError("config: gnn_width must be >= 1 and gnn_layers >= 0")
        if self.gnn_degree < 0 or (self.gnn_degree and self.policy != "gnn"):
            raise PatrolError("config: gnn_degree is >= 0, and a setting of --policy gnn")
        if self.targets and self.policy != "gnn":
            raise PatrolError("config: targets is a block of the graph network's observation")
        if self.policy == "gnn" and self.teachers:
            raise PatrolError("config: distillation (teachers) takes an mlp or gru student")
        if self.policy == "gru" and self.num_envs % self.num_minibatches:
            raise PatrolError(
                f"config: a GRU's minibatches are whole games' sequences: num_envs "
                f"({self.num_envs}) must divide into num_minibatches ({self.num_minibatches})"
            )
        samples = self.minibatch_samples
        if self.grad_chunk < 0 or (self.grad_chunk and samples % self.grad_chunk):
            raise PatrolError(
                f"config: grad_chunk ({self.grad_chunk}) must be 0 (automatic) or divide a "
                f"minibatch's {samples} samples"
            )
        if self.policy == "gru" and self.memory_size < 1:
            raise PatrolError("config: memory_size must be >= 1")
        check_choice(self.oracle_model, ORACLE_MODES, "config: oracle_model")
        check_choice(self.belief_mode, BELIEF_MODES, "config: belief_mode")
        check_choice(self.reward_signal, REWARD_SIGNALS, "config: reward_signal")
        costs = (self.idleness_cost, self.idleness_limit, self.overdue_cost)
        if not all(c >= 0 for c in costs) or (any(costs[:2]) and self.instances):
            raise PatrolError(
                "config: idleness_cost, idleness_limit and overdue_cost must be >= 0, and the "
                "first two train on one instance"
            )
        if self.idleness_games != "all" and self.idleness_games not in self.model_names:
            raise PatrolError(
                f"config: idleness_games is 'all' or a model's, not {self.idleness_games!r}"
            )
        if self.reward_signal == "expected" and not self.belief:
            raise PatrolError("config: reward_signal 'expected' needs the belief block (--belief)")
        if self.particles < 0 or self.advantage_floor < 0:
            raise PatrolError("config: particles and advantage_floor must be >= 0")
        if not (0.0 <= self.belief_switch <= 1.0 and 0.0 <= self.belief_hesitation < 1.0):
            raise PatrolError(
                "config: belief_switch must be in [0, 1] and belief_hesitation in [0, 1)"
            )
        if (self.belief_switch or self.belief_hesitation) and not self.belief:
            raise PatrolError("config: belief_switch and belief_hesitation need the belief block")
        if self.pair_hypotheses and not (self.belief and self.belief_mode == "particles"):
            raise PatrolError(
                "config: pair_hypotheses weighs pairs in the particles belief "
                "(--belief-mode particles)"
            )
        if self.distill_when == "belief" and self.teachers and not self.belief:
            raise PatrolError("config: distill_when 'belief' needs the belief block (--belief)")
        check_choice(self.lr_schedule, SCHEDULES, "config: lr_schedule")
        check_choice(self.activation, ACTIVATIONS, "config: activation")
        if not 0 < self.gamma <= 1 or not 0 <= self.gae_lambda <= 1:
            raise PatrolError("config: gamma must be in (0, 1] and gae_lambda in [0, 1]")
        if self.lr <= 0 or self.clip_eps <= 0:
            raise PatrolError("config: lr and clip_eps must be > 0")
        return self

    @property
    def named_attackers(self) -> list[str]:
        """The names ``attacker`` lists, as written (each ``+`` part's comma list)."""
        return [p for part in self.attacker.split("+") for p in split_attackers(part)]

    @property
    def model_names(self) -> list[str]:
        """The game's attacker models: ``models``, or every registered one but the held-out
        ones, and what else ``attacker`` names: members of the scoring family (``family``,
        ``score:...``) and held-out models (e.g. ``NONE``), as a game's models are
        (:func:`patrolrl.game.params.game_models`)."""
        from patrolrl.game.attackers import attacker_names, canonical_name, registered_names
        from patrolrl.game.family import is_member_name

        names = [canonical_name(n) for n in self.models] if self.models else attacker_names()
        held = registered_names()
        named = [canonical_name(n) for n in self.named_attackers]
        extra = [n for n in named if is_member_name(n) or n in held]
        return names + [n for n in dict.fromkeys(extra) if n not in names]

    @property
    def known_models(self) -> list[str]:
        """The game's models but ``family`` and ``priority`` (drawn members): the belief's."""
        from patrolrl.game.family import FAMILY, PRIORITY

        return [n for n in self.model_names if n not in (FAMILY, PRIORITY)]

    def with_models(self) -> TrainConfig:
        """This config with its models named (``models=()`` becomes the registered ones), as
        a run records it: a model registered later changes nothing for the run."""
        return self if self.models else self.replace(models=tuple(self.model_names))

    def replace(self, **changes: Any) -> TrainConfig:
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise PatrolError(f"config: unknown setting {sorted(unknown)[0]!r}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        for key in LIST_SETTINGS:
            d[key] = None if d[key] is None else list(d[key])
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "config") -> TrainConfig:
        if not isinstance(data, dict):
            raise PatrolError(f"{source}: expected a JSON object of settings")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise PatrolError(f"{source}: unknown setting {unknown[0]!r}")
        data = dict(data)
        for key in [k for k in ("hidden", "team_sizes") if k in data]:
            try:
                if not isinstance(data[key], list | tuple):
                    raise TypeError  # a string or a number is not read digit by digit
                data[key] = tuple(int(h) for h in data[key])
            except (TypeError, ValueError):
                raise PatrolError(f"{source}: {key} must be a list of whole numbers") from None
        if "teachers" in data:
            if isinstance(data["teachers"], str) or not isinstance(data["teachers"], list | tuple):
                raise PatrolError(f"{source}: teachers must be a list of run directories")
            data["teachers"] = tuple(str(t) for t in data["teachers"])
        if "models" in data:
            if isinstance(data["models"], str):
                data["models"] = [m for m in data["models"].split(",") if m.strip()]
            if not isinstance(data["models"], list | tuple):
                raise PatrolError(f"{source}: models must be a list of attacker model names")
            from patrolrl.game.attackers import canonical_name

            data["models"] = tuple(canonical_name(str(m)) for m in data["models"])
        for key in ("attacker_weights", "dr_reference"):
            if data.get(key) is not None:
                data[key] = tuple(float(w) for w in data[key])
        defaults = cls()
        for key, value in data.items():
            expected = type(getattr(defaults, key))
            if expected in (int, float) and isinstance(value, bool):
                raise PatrolError(f"{source}: {key} must be a number, got {value!r}")
            if expected is float and isinstance(value, int):
                data[key] = float(value)
            elif expected in (int, float, bool, str) and not isinstance(data[key], expected):
                raise PatrolError(f"{source}: {key} must be {expected.__name__}, got {value!r}")
        try:
            return cls(**data).validate()
        except TypeError as exc:
            raise PatrolError(f"{source}: {exc}") from None


# The paper's DR patroller (uniform DR on the paper's state): TrainConfig's defaults before
# they became the recommended patroller's. The experiments start from it (stages.base_config),
# and it fills what an older run's config.json lacks (training.policy.read_run).
PAPER_SETTINGS: dict[str, Any] = {
    "dr_mode": "uniform",
    "per_model_advantages": False,
    "last_capture": False,
    "belief": False,
}
# The recommended DR settings that differ from the paper's: TrainConfig's own defaults
# (docs/dr.md), for callers that start from the paper's settings.
DR_DEFAULTS: dict[str, Any] = {k: getattr(TrainConfig(), k) for k in PAPER_SETTINGS}
