"""Robust patrollers by PSRO (a double-oracle loop), in the manner of OpenSpiel's ``psro_v2``.

The populations start with the six attacker models and one patroller, a DR patroller trained
against them. Each round:

1. solve the zero-sum meta-game over the payoffs so far (:mod:`.metagame`);
2. train a best-response attacker against the patrollers' meta-strategy; the patrollers'
   mixed return against it is the round's *exploitability* figure (higher is better: what
   the mixture still earns against an attacker trained to beat it);
3. solve again, and train a best-response patroller against the attackers' meta-strategy
   (models and learned attackers, drawn through the game's attacker interface);
4. play the new patroller and the new attacker against everyone (the new payoff cells).

A final round measures the last meta-strategy against a fresh best response. ``OUT`` holds
``robust.csv`` (one row per round), ``robust.png``, ``payoffs.json``, every patroller's run
directory and attacker's directory, and ``final/`` (a mixture directory that plays the final
meta-strategy, usable wherever a run directory is). Every stage is checkpointed: run the same
command again (``--resume``) and it continues from the last finished stage, and inside a
stage from its trainer's last checkpoint.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from patrolrl.adversaries.learned import load_attacker, with_learned_attackers
from patrolrl.adversaries.train import AttackerConfig
from patrolrl.errors import PatrolError
from patrolrl.experiments.evaluate import evaluate
from patrolrl.experiments.exploit import attacker_game
from patrolrl.experiments.metagame import solve_zero_sum
from patrolrl.fileio import atomic_write_text
from patrolrl.instances import Instance
from patrolrl.patrollers import get_patroller
from patrolrl.patrollers.mixture import load_mixture, write_mixture
from patrolrl.provenance import git_commit, machine_info
from patrolrl.training.config import TrainConfig
from patrolrl.training.ppo import DR_MODES, DRSetting, env_params_for


@dataclass(frozen=True)
class RobustConfig:
    rounds: int = 3
    patroller_steps: int = 4_000_000
    attacker_steps: int = 200_000
    episodes: int = 1000
    sees: str = "all"
    seed: int = 0


class Robust:
    """One PSRO run in ``out``; :meth:`run` does (or resumes) it."""

    def __init__(
        self,
        instance: Instance,
        out: str | Path,
        config: RobustConfig,
        patroller_config: TrainConfig,
        attacker_config: AttackerConfig,
        show_progress: bool = True,
        command: str | None = None,
    ) -> None:
        self.instance, self.out, self.config = instance, Path(out), config
        self.pcfg = patroller_config.replace(attacker="dr")
        self.acfg = attacker_config
        self.show = show_progress
        self.command = command
        self.params = env_params_for(self.pcfg, instance)
        self.models = list(self.params.models.names)
        self.state_path = self.out / "robust.json"
        self.t0 = time.perf_counter()
        self.state: dict[str, Any] = {
            "patrollers": [],
            "attackers": [],
            "payoffs": {},
            "payoff_se": {},
            "rounds": [],
            "wall_seconds": 0.0,
        }
        if self.state_path.exists():
            self.state = json.loads(self.state_path.read_text())
            self.state.setdefault("payoff_se", {})

    # ------------------------------------------------------------------ bookkeeping
    def _save(self) -> None:
        self.state["wall_seconds"] = self.state.get("wall_seconds", 0.0) + (
            time.perf_counter() - self.t0
        )
        self.t0 = time.perf_counter()
        atomic_write_text(self.state_path, json.dumps(self.state, indent=1) + "\n")

    def _columns(self) -> list[str]:
        return self.models + self.state["attackers"]

    def _payoff(self) -> np.ndarray:
        p = self.state["payoffs"]
        return np.array(
            [[p[f"{i}|{j}"] for j in self._columns()] for i in self.state["patrollers"]]
        )

    def _fill_payoffs(self) -> None:
        """Evaluate every missing (patroller, attacker) cell: its mean and standard error."""
        pay, se = self.state["payoffs"], self.state["payoff_se"]
        for name in self.state["patrollers"]:
            missing = [a for a in self._columns() if f"{name}|{a}" not in pay]
            if not missing:
                continue
            spec = get_patroller(self.out / "patrollers" / name)
            opponents = [
                a if a in self.models else load_attacker(self.out / "attackers" / a)
                for a in missing
            ]
            results = evaluate(
                spec,
                self.params,
                opponents,
                self.config.episodes,
                self.config.seed,
                name=name,
                show_progress=self.show,
            )
            for a, cell in zip(missing, results, strict=True):
                pay[f"{name}|{a}"] = cell.mean_return
                se[f"{name}|{a}"] = cell.stderr
            self._save()

    # ------------------------------------------------------------------ oracles
    def _train_patroller(self, name: str, weights: np.ndarray) -> None:
        """A best-response patroller against the attackers' mixture ``weights``."""
        from patrolrl.training.run import train_run

        run_dir = self.out / "patrollers" / name
        attackers = [load_attacker(self.out / "attackers" / a) for a in self.state["attackers"]]
        params = with_learned_attackers(self.params, attackers, weights)
        dr = DRSetting.from_config(self.pcfg)
        dr = dr.replace(
            base_weights=jnp.asarray(params.attacker_weights, jnp.float32),
            reference=jnp.zeros(len(weights), jnp.float32),
        )
        status = run_dir / "status.json"
        if status.exists() and json.loads(status.read_text()).get("finished"):
            return
        resume = (run_dir / "config.json").exists()
        seed = self.config.seed + len(self.state["patrollers"])
        train_run(
            self.pcfg.replace(seed=seed),
            self.instance,
            run_dir,
            resume=resume,
            show_progress=self.show,
            command=self.command,
            env_params=params,
            dr=dr,
            model_names=self._columns(),
        )

    def _mixture(self, weights: np.ndarray) -> Any:
        members = [self.out / "patrollers" / n for n in self.state["patrollers"]]
        where = write_mixture(self.out / "meta", members, weights)
        return load_mixture(where)

    def _train_attacker(self, name: str, weights: np.ndarray) -> None:
        """A best-response attacker against the patrollers' mixture ``weights``."""
        from patrolrl.adversaries.train import train_attacker

        mixture = self._mixture(weights)
        where = self.out / "attackers" / name
        train_attacker(
            dataclasses.replace(
                self.acfg, seed=self.config.seed + 1000 + len(self.state["attackers"])
            ),
            attacker_game(mixture, self.params),
            where,
            meta={"patroller": "meta-strategy", "weights": np.asarray(weights).tolist()},
            resume=where.exists(),
            show_progress=self.show,
            label=f"best response {name}",
        )

    # ------------------------------------------------------------------ the loop
    def run(self) -> dict[str, Any]:
        st = self.state
        self.out.mkdir(parents=True, exist_ok=True)
        if not st["patrollers"]:
            six = np.ones(len(self.models)) / len(self.models)
            self._train_patroller("P0", six)
            st["patrollers"].append("P0")
            self._save()
        self._fill_payoffs()
        while len(st["rounds"]) <= self.config.rounds:
            r = len(st["rounds"])
            x, _, value = solve_zero_sum(self._payoff())
            att = f"A{r + 1}"
            self._train_attacker(att, x)
            if att not in st["attackers"]:
                st["attackers"].append(att)
                self._save()
            self._fill_payoffs()
            m = self._payoff()
            exploit = float(x @ m[:, -1])
            se = np.array([st["payoff_se"][f"{p}|{att}"] for p in st["patrollers"]])
            row = {
                "round": r,
                "patrollers": len(st["patrollers"]),
                "attackers": len(self._columns()),
                "meta_value": value,
                "vs_best_response": exploit,
                "vs_best_response_stderr": float(np.sqrt(np.sum((x * se) ** 2))),
                "gap": value - exploit,
                "best_single_vs_best_response": float(m[:, -1].max()),
                "patroller_weights": x.tolist(),
            }
            if r < self.config.rounds:
                _, y, _ = solve_zero_sum(m)
                name = f"P{r + 1}"
                self._train_patroller(name, y)
                if name not in st["patrollers"]:
                    st["patrollers"].append(name)
                row["attacker_weights"] = y.tolist()
                self._fill_payoffs()
            st["rounds"].append(row)
            self._save()
            self._write_outputs()
        final = write_mixture(
            self.out / "final",
            [self.out / "patrollers" / n for n in st["patrollers"]],
            st["rounds"][-1]["patroller_weights"],
        )
        self._write_outputs()
        return {"rounds": st["rounds"], "final": str(final)}

    def _write_outputs(self) -> None:
        from patrolrl.experiments.plots import plot_robust

        rows = self.state["rounds"]
        keys = [
            "round",
            "patrollers",
            "attackers",
            "meta_value",
            "vs_best_response",
            "vs_best_response_stderr",
            "gap",
            "best_single_vs_best_response",
        ]
        lines = [",".join(keys)] + [
            ",".join(f"{r[k]:.6g}" if isinstance(r[k], float) else str(r[k]) for k in keys)
            for r in rows
        ]
        atomic_write_text(self.out / "robust.csv", "\n".join(lines) + "\n")
        atomic_write_text(
            self.out / "payoffs.json",
            json.dumps(
                {
                    "patrollers": self.state["patrollers"],
                    "attackers": self._columns(),
                    "payoff": self._payoff().tolist(),
                },
                indent=1,
            )
            + "\n",
        )
        run = {
            "command": self.command,
            "commit": git_commit(),
            "instance": self.instance.name,
            "config": asdict(self.config),
            "patroller_config": self.pcfg.to_dict(),
            "attacker_config": self.acfg.to_dict(),
            "wall_seconds": self.state.get("wall_seconds"),
            "machine": machine_info(),
        }
        atomic_write_text(self.out / "run.json", json.dumps(run, indent=1) + "\n")
        if rows:
            plot_robust(rows, self.out / "robust.png", self.instance.name)


def patroller_config(steps: int, quick: bool = False) -> TrainConfig:
    """The patrollers' training: the recommended DR settings (docs/dr.md) at ``steps``."""
    cfg = TrainConfig(total_steps=steps)
    if quick:
        cfg = cfg.replace(num_envs=32, num_steps=32, num_minibatches=2, update_epochs=2)
    if DR_MODES[cfg.dr_mode] == DR_MODES["regret"]:
        raise PatrolError("robust: the regret draw needs per-model references; use balanced")
    return cfg
