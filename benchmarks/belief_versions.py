"""Two versions of the belief filter in one process: env steps per second of 1024 games of a
10-vertex instance under DR over the six, played by MI-P (as in ``belief_cost.py``), with the
models belief and with the particle belief of 64 particles, each under the installed
``patrolrl.game.belief`` and under another version of that module's file, timed in turns
(a round times each of the four once; each one's best is kept), so that the speed-ups compare
like with like on a noisy machine.

    git show c424010:src/patrolrl/game/belief.py > /tmp/belief_before.py
    python benchmarks/belief_versions.py /tmp/belief_before.py [--rounds 6] [--json]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
from pathlib import Path

import patrolrl.game.belief as installed
import patrolrl.game.dynamics as dynamics
import patrolrl.game.env as env
from patrolrl.game.types import ObsConfig
from patrolrl.provenance import git_commit, machine_info

SETTINGS = {
    "models": ObsConfig(belief=True),
    "particles=64": ObsConfig(belief=True, belief_mode="particles", particles=64),
}


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# the streams and their timing in turns, as belief_cost.py builds and times them
_cost = _load(Path(__file__).with_name("belief_cost.py"), "belief_cost")


def _use(module) -> None:
    """Point the game at ``module``'s filter: the names ``game.dynamics`` and ``game.env``
    imported, which are all the MLP stream timed here calls (the graph network's features
    read the belief through ``game.graph_obs``, which this leaves as installed)."""
    dynamics.update_belief, dynamics.capture_odds = module.update_belief, module.capture_odds
    env.init_belief, env.belief_block = module.init_belief, module.belief_block


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("other", type=Path, help="another version of src/patrolrl/game/belief.py")
    ap.add_argument("--rounds", type=int, default=6, help="timed rounds after compilation")
    ap.add_argument("--envs", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--json", action="store_true", help="print JSON only")
    args = ap.parse_args()
    versions = {"other": _load(args.other, "belief_other"), "installed": installed}
    runs = {}
    for version, module in versions.items():
        _use(module)  # traced now: each stream keeps the filter it was built with
        for setting, obs in SETTINGS.items():
            runs[f"{setting}/{version}"] = _cost.compiled(obs, 10, args.envs, args.steps)
    _use(installed)
    best = _cost.best_in_turns(runs, args.envs, args.steps, args.rounds)
    ratios = {
        f"{s}: installed / other": best[f"{s}/installed"] / best[f"{s}/other"] for s in SETTINGS
    }
    for version in versions:
        ratios[f"particles=64 / models, {version}"] = (
            best[f"particles=64/{version}"] / best[f"models/{version}"]
        )
    ratios["particles=64 installed / models other"] = (
        best["particles=64/installed"] / best["models/other"]
    )
    result = {
        "benchmark": "belief_versions",
        "other": str(args.other),
        "envs": args.envs,
        "steps_per_env": args.steps,
        "steps_per_second": best,
        "ratios": ratios,
        "commit": git_commit(),
        "machine": machine_info(),
    }
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        for name, r in best.items():
            print(f"{name:>24}: {r:12,.0f} steps/s")
        for name, r in ratios.items():
            print(f"{name:>40}: {r:.3f}")


if __name__ == "__main__":
    main()
