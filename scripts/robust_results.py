"""PSRO against DR-PPO: how exploitable is each, on instance seeds 0 and 1?

    python scripts/robust_results.py [--out results/robust] [--rounds 3]
        [--steps-per-round 4000000] [--attacker-steps 200000] [--episodes 1000]

For each instance seed and each attacker sight (``static``: an intruder who cannot watch;
``all``: SPEC section 3's watching intruder, on seed 0 only), runs ``patrolrl robust``, and
``patrolrl exploit`` against the DR-PPO patroller trained at the defaults on that instance
(``results/table1/runs/DR-PPO-belief`` for seed 0, ``results/dr_unseen/instance_seed_1``
for seed 1) with the same attacker budget. Writes ``summary.md``/``summary.json`` with the
commands, the commit and the wall time. Every step resumes where it stopped.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from patrolrl.fileio import atomic_write_text
from patrolrl.provenance import script_record

DR_PPO = {0: "results/table1/runs/DR-PPO-belief", 1: "results/dr_unseen/instance_seed_1"}


def run(cmd: list[str]) -> None:
    print("$", " ".join(cmd), file=sys.stderr, flush=True)
    subprocess.run(cmd, check=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/robust"))
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps-per-round", type=int, default=4_000_000)
    ap.add_argument("--attacker-steps", type=int, default=200_000)
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument(
        "--watching",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="Also run the watching attacker (SPEC section 3) on seed 0.",
    )
    args = ap.parse_args()
    t0 = time.perf_counter()
    cases = [(int(s), "static") for s in args.seeds.split(",")]
    cases += [(0, "all")] if args.watching else []
    rows = []
    for seed, sees in cases:
        where = args.out / f"seed{seed}-{sees}"
        rounds = args.rounds if sees == "static" else min(args.rounds, 2)
        robust = ["patrolrl", "robust", "--out", str(where / "psro"), "--vertices", "10"]
        robust += ["--instance-seed", str(seed), "--attacker-sees", sees, "--rounds", str(rounds)]
        robust += ["--steps-per-round", str(args.steps_per_round)]
        robust += ["--attacker-steps", str(args.attacker_steps), "--episodes", str(args.episodes)]
        robust += ["--no-progress"]
        if (where / "psro" / "robust.json").exists():
            robust.append("--resume")
        run(robust)
        exploit = ["patrolrl", "exploit", DR_PPO[seed], "--out", str(where / "dr_ppo")]
        exploit += ["--steps", str(args.attacker_steps), "--episodes", str(args.episodes)]
        exploit += ["--attacker-sees", sees, "--json", "--no-progress"]
        if (where / "dr_ppo" / "attacker").exists():
            exploit.append("--resume")
        run(exploit)
        psro = [
            {
                "round": int(x["round"]),
                "meta": x["meta_value"],
                "vs_br": x["vs_best_response"],
                "vs_br_stderr": x.get("vs_best_response_stderr", float("nan")),
            }
            for x in json.loads((where / "psro" / "robust.json").read_text())["rounds"]
        ]
        dr = json.loads((where / "dr_ppo" / "exploit.json").read_text())
        rows.append(
            {
                "instance_seed": seed,
                "attacker_sees": sees,
                "psro_rounds": psro,
                "psro_final_vs_br": psro[-1]["vs_br"],
                "psro_final_vs_br_stderr": psro[-1]["vs_br_stderr"],
                "dr_ppo": DR_PPO[seed],
                "dr_ppo_vs_br": dr["best_response_return"],
                "dr_ppo_vs_br_stderr": dr["best_response_stderr"],
                "dr_ppo_worst_model": dr["worst_model_return"],
            }
        )
    md = [
        "| instance seed | attacker sees | PSRO meta-strategy vs BR, per round | "
        "PSRO final vs BR | DR-PPO vs BR | DR-PPO worst model |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        per_round = ", ".join(f"{x['vs_br']:.3f}" for x in r["psro_rounds"])
        md.append(
            f"| {r['instance_seed']} | {r['attacker_sees']} | {per_round} | "
            f"{r['psro_final_vs_br']:.3f} ± {r['psro_final_vs_br_stderr']:.3f} | "
            f"{r['dr_ppo_vs_br']:.3f} ± "
            f"{r['dr_ppo_vs_br_stderr']:.3f} | {r['dr_ppo_worst_model']:.2f} |"
        )
    atomic_write_text(args.out / "summary.md", "\n".join(md) + "\n")
    record = script_record(time.perf_counter() - t0, settings=vars(args) | {"out": str(args.out)})
    atomic_write_text(
        args.out / "summary.json", json.dumps({"rows": rows, **record}, indent=1) + "\n"
    )


if __name__ == "__main__":
    main()
