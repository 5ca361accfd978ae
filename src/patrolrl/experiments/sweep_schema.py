"""The sweep file's schema: ``SWEEP.yaml`` checked by pydantic models before anything runs.

:func:`load_sweep` reads the file with a safe loader and :func:`parse_sweep` checks it:

- ``base``: train settings (the fields of a run's ``config.json``), ``steps`` (for
  ``total_steps``) and the instance options; each value is checked against the setting's
  type (:mod:`patrolrl.experiments.sweep_settings`).
- ``grid``: ``setting: [values]``; ``random``: ``samples`` and ``setting: {KIND: ARGS}``
  (``loguniform``, ``uniform``, ``randint`` or ``choice``); each value, bound and choice is
  checked the same way.
- ``seeds`` (distinct integers), ``metric``, ``episodes``, ``search`` (``basic`` or
  ``optuna``), ``scheduler`` (``none``, ``asha`` or ``pbt``), ``pbt`` (its options),
  ``reference`` (a ``table1.csv``) and ``sample_seed``.

Then every grid combination, with the random settings at their bounds and choices, must
make a valid config and instance. Every problem is one :class:`PatrolError` line that names
the file, the key and the problem.
"""

import itertools
import math
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    model_validator,
)

from patrolrl.errors import PatrolError
from patrolrl.experiments.sweep import (
    Sweep,
    Trial,
    candidates,
    metric_names,
    model_weights,
    trial_config,
    trial_instance,
)
from patrolrl.experiments.sweep_settings import PBT_MUTABLE, Positive, settings_model
from patrolrl.training.config_files import reference_from_table

KINDS = ("choice", "loguniform", "randint", "uniform")
STRICT = ConfigDict(extra="forbid", strict=True)
MAX_CHECKS = 4096  # trial configs checked one by one; beyond, each value on its own

Pair = Annotated[list[float], Field(min_length=2, max_length=2)]


def _unique(seeds: list[int]) -> list[int]:
    for i, s in enumerate(seeds):
        if s in seeds[:i]:
            raise ValueError(f"seed {s} appears twice")
    return seeds


def _metric(name: str) -> str:
    if name not in metric_names():
        raise ValueError(f"{name!r} is not one of {', '.join(metric_names())}")
    return name


def _lower(v: Any) -> Any:
    return v.lower() if isinstance(v, str) else v


def _empty(v: Any) -> Any:
    return {} if v is None else v  # `grid:` with nothing under it


class _Range(BaseModel):
    model_config = STRICT

    @model_validator(mode="after")
    def _ordered(self) -> "_Range":
        kind = next(iter(type(self).model_fields))
        low, high = getattr(self, kind)
        if not low < high or (kind == "loguniform" and low <= 0):
            need = "0 < low < high" if kind == "loguniform" else "low < high"
            raise ValueError(f"needs {need}, got [{low}, {high}]")
        return self


class LogUniform(_Range):
    loguniform: Pair


class Uniform(_Range):
    uniform: Pair


class RandInt(_Range):
    randint: Annotated[list[int], Field(min_length=2, max_length=2)]


class Choice(BaseModel):
    model_config = STRICT
    choice: Annotated[list[Any], Field(min_length=1)]


def _kind(v: Any) -> str | None:
    return next(iter(v)) if isinstance(v, dict) and len(v) == 1 else None


Distribution = Annotated[
    Annotated[LogUniform, Tag("loguniform")]
    | Annotated[Uniform, Tag("uniform")]
    | Annotated[RandInt, Tag("randint")]
    | Annotated[Choice, Tag("choice")],
    Discriminator(
        _kind,
        custom_error_type="distribution",
        custom_error_message=f"must be {{KIND: ARGS}}, KIND one of {', '.join(KINDS)}",
    ),
]


class RandomBlock(BaseModel):
    """``samples`` and the random settings, each ``{KIND: ARGS}``."""

    model_config = ConfigDict(extra="allow", strict=True)
    __pydantic_extra__: dict[str, Distribution] = Field(init=False)
    samples: Annotated[int, Field(ge=1)] = 1


class PBTOptions(BaseModel):
    model_config = STRICT
    interval: Positive | None = None  # env steps between PBT's decisions
    quantile: Annotated[float, Field(gt=0, le=0.5)] = 0.25
    resample: Annotated[float, Field(ge=0, le=1)] = 0.25
    synch: bool = False  # decide when every trial has reached the interval, not as each does


class SweepFile(BaseModel):
    """The top level of ``SWEEP.yaml``."""

    model_config = STRICT
    base: Annotated[dict[str, Any], BeforeValidator(_empty)] = {}
    grid: Annotated[
        dict[str, Annotated[list[Any], Field(min_length=1)]], BeforeValidator(_empty)
    ] = {}
    random: Annotated[RandomBlock, BeforeValidator(_empty)] = RandomBlock()
    seeds: Annotated[list[int], Field(min_length=1), AfterValidator(_unique)] = [0]
    metric: Annotated[str, AfterValidator(_metric)] = "return/worst"
    episodes: Positive = 1000
    search: Annotated[Literal["basic", "optuna"], BeforeValidator(_lower)] = "basic"
    scheduler: Annotated[Literal["none", "asha", "pbt"], BeforeValidator(_lower)] = "none"
    pbt: PBTOptions | None = None
    reference: str | None = None
    sample_seed: int = 0

    @property
    def drawn(self) -> dict[str, Any]:
        return dict(self.random.__pydantic_extra__ or {})

    @model_validator(mode="after")
    def _together(self) -> "SweepFile":
        drawn = self.drawn
        for key in drawn:
            if key in self.grid:
                raise ValueError(f"random: {key} is also in grid")
        given = {k: w for w, keys in (("base", self.base), ("grid", self.grid)) for k in keys}
        given.update((k, "random") for k in drawn)
        if "instance" in given and "vertices" in given:
            raise ValueError(
                f"instance ({given['instance']}) and vertices ({given['vertices']}) are "
                "exclusive: give one"
            )
        if self.metric == "normalized/min" and self.reference is None:
            raise ValueError("metric normalized/min needs reference: a table1.csv")
        if self.search == "optuna":
            if self.grid:
                raise ValueError(
                    "grid: search optuna draws every setting: give the values as "
                    "random: {SETTING: {choice: [...]}}"
                )
            if len(self.seeds) > 1:
                raise ValueError("seeds: search optuna runs each draw once: give one seed")
            if not drawn:
                raise ValueError("random: search optuna needs settings to draw")
            for key, dist in drawn.items():
                if isinstance(dist, Choice) and not all(
                    isinstance(v, str | int | float | bool) for v in dist.choice
                ):
                    raise ValueError(f"random: {key}: optuna's choices are single values")
        if self.pbt is not None and self.scheduler != "pbt":
            raise ValueError("pbt: takes effect with scheduler: pbt")
        if self.scheduler == "pbt":
            if self.search != "basic":
                raise ValueError("scheduler pbt runs the basic search, not search optuna")
            if not drawn:
                raise ValueError("scheduler pbt changes the random settings: give some")
            for key in drawn:
                if key not in PBT_MUTABLE:
                    raise ValueError(
                        f"random: {key}: PBT cannot change it during training (it can "
                        f"change {', '.join(PBT_MUTABLE)}); sweep it in grid"
                    )
        return self


def _where(loc: tuple[Any, ...]) -> str:
    text = ""
    for part in loc:
        text += f"[{part}]" if isinstance(part, int) else (": " if text else "") + str(part)
    return text


def _one_line(
    exc: ValidationError, source: str, prefix: tuple[Any, ...] = (), after: tuple[Any, ...] = ()
) -> PatrolError:
    """A pydantic error as one line: the file, where (the key) and the problem. ``prefix``
    goes before the error's location, ``after`` after its first part (the key)."""
    err = exc.errors(include_url=False)[0]
    loc = tuple(err["loc"])
    loc = (*prefix, *loc[:1], *after, *loc[1:]) if after else (*prefix, *loc)
    loc = tuple(p for i, p in enumerate(loc) if i == 0 or p != loc[i - 1])  # a union's tag
    kind = err["type"]
    if kind == "extra_forbidden":
        *parent, name = (*prefix, *err["loc"])
        if not parent:
            known = ", ".join(SweepFile.model_fields)
            return PatrolError(f"{source}: unknown key {name!r} (known: {known})")
        what = "setting" if parent[0] in ("base", "grid", "random") else "key"
        hint = " (the training seeds are the sweep's seeds)" if name == "seed" else ""
        return PatrolError(f"{source}: {_where(tuple(parent))}: unknown {what} {name!r}{hint}")
    if kind in ("model_type", "dict_type", "model_attributes_type"):
        problem = "expected a mapping"
    elif kind == "value_error":
        problem = str(err["ctx"]["error"])
    else:
        problem = err["msg"]
    where = _where(loc)
    return PatrolError(f"{source}: {where}: {problem}" if where else f"{source}: {problem}")


def _check(values: dict[str, Any], source: str, prefix: tuple[Any, ...], after=()) -> None:
    try:
        settings_model().model_validate(values)
    except ValidationError as exc:
        raise _one_line(exc, source, prefix, after) from None


def _check_values(f: SweepFile, source: str) -> None:
    """Every given value against its setting's type."""
    _check(f.base, source, ("base",))
    for key, values in f.grid.items():
        for i, v in enumerate(values):
            _check({key: v}, source, ("grid",), (i,))
    for key, dist in f.drawn.items():
        kind = next(iter(type(dist).model_fields))
        for i, v in enumerate(getattr(dist, kind)):
            _check({key: v}, source, ("random",), (kind, i))


def check_trials(sweep: Sweep, source: str) -> None:
    """Every grid combination (the random settings at their bounds and choices) makes a
    valid config and instance: checked now, not mid-sweep."""
    values = candidates(sweep)
    if math.prod(len(v) for v in values.values()) <= MAX_CHECKS:
        combos = [dict(zip(values, c, strict=True)) for c in itertools.product(*values.values())]
    else:
        first = {k: v[0] for k, v in values.items()}
        combos = [{**first, k: x} for k, v in values.items() for x in v]
    seen: set[str] = set()
    for settings in combos:
        trial = Trial("check", settings, sweep.seeds[0])
        try:
            config, options = trial_config(sweep, trial, source)
        except PatrolError as exc:
            if str(exc).startswith(source):
                raise
            raise PatrolError(f"{source}: {trial.group}: {exc}") from None
        models = repr((config.attacker, config.attacker_weights))
        if models not in seen:  # the attacker models, as the trainer reads them
            seen.add(models)
            try:
                model_weights(config)
            except PatrolError as exc:
                raise PatrolError(f"{source}: attacker: {exc}") from None
        key = repr(sorted(options.items()))
        if key not in seen:
            seen.add(key)
            trial_instance(options, source)


def parse_sweep(data: Any, source: str = "sweep") -> Sweep:
    """Check a sweep's keys and values (:class:`SweepFile`, every setting, every trial's
    config and instance); every problem is one :class:`PatrolError` line."""
    try:
        f = SweepFile.model_validate(data)
    except ValidationError as exc:
        raise _one_line(exc, source) from None
    _check_values(f, source)
    reference = None
    if f.reference is not None:
        reference = reference_from_table(f.reference, option=f"{source}: reference")
    drawn = {k: d.model_dump() for k, d in f.drawn.items()}
    pbt = (f.pbt or PBTOptions()).model_dump() if f.scheduler == "pbt" else {}
    sweep = Sweep(
        base=dict(f.base),
        grid={k: list(v) for k, v in f.grid.items()},
        random=drawn,
        samples=f.random.samples if drawn else 0,
        seeds=list(f.seeds),
        metric=f.metric,
        episodes=f.episodes,
        search=f.search,
        scheduler=f.scheduler,
        pbt=pbt,
        reference=reference,
        sample_seed=f.sample_seed,
        source=data,
    )
    check_trials(sweep, source)
    if sweep.scheduler == "pbt" and sweep.trial_count() < 2:
        raise PatrolError(f"{source}: scheduler pbt needs a population of 2 trials or more")
    return sweep


def load_sweep(path: str | Path) -> Sweep:
    """Parse and check ``SWEEP.yaml``; every problem is one :class:`PatrolError` line."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise PatrolError(f"{path}: no such file") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise PatrolError(f"{path}: not valid YAML{where}") from None
    return parse_sweep(data, str(path))
