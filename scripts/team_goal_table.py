"""Issue 24's bar for a learned team on one map and team size, from `evaluate --json` files:
the mean return against each of the six models, the mean over them, and the worst idleness
with no attacker, for each strategy; then whether the learned team is ahead of the best
baseline on at least 5 of the 6 and on the mean, and its worst idleness over Cyclic's.

    python scripts/team_goal_table.py --label "N = 2 on grid" \
        --baseline Cyclic=results/teams_maps/eval-grid-cyclic-N2.json \
        --baseline HCR=results/teams_maps/eval-grid-hcr-N2.json \
        --baseline MI-P=results/teams_maps/eval-grid-mip-N2.json \
        --team "MLP team"=results/teams_maps/eval-grid-limit1300-none-24M-N2.json

The baselines may instead be a ``patrolrl reproduce teams`` table's rows of one instance and
team size:

    python scripts/team_goal_table.py --table results/teams/teams.csv --instance grid \
        --patrollers 2 --team "MLP team"=results/teams_maps/eval-grid-limit1300-none-24M-N2.json

Prints a markdown table (the best of each column in bold) and the verdict; ``--json``
prints the same as JSON.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

SIX = ("MIA", "AIA", "MISA", "SIA", "MVA", "PA")


def cells(path: str) -> dict[str, dict]:
    """``{attacker: cell}`` of an `evaluate --json` file."""
    return {c["attacker"].upper(): c for c in json.loads(Path(path).read_text())}


def summarize(got: dict[str, dict]) -> dict[str, float]:
    """The six's mean returns, their mean, and the worst idleness with no attacker (nan if
    there is no such cell), of ``{attacker: cell}``."""
    out = {m: float(got[m]["mean_return"]) for m in SIX}
    out["mean"] = sum(out[m] for m in SIX) / len(SIX)
    out["worst_idleness"] = float(got.get("NONE", {}).get("worst_idleness", float("nan")))
    return out


def row(path: str) -> dict[str, float]:
    """:func:`summarize` of an `evaluate --json` file."""
    return summarize(cells(path))


def table_rows(path: str, instance: str, patrollers: int) -> dict[str, dict[str, float]]:
    """Each strategy's :func:`row` from a ``reproduce teams`` CSV, for ``instance`` (with or
    without its ``-seed0``) and team size ``patrollers``."""
    with open(path) as fh:
        cells = [
            r
            for r in csv.DictReader(fh)
            if r["instance"] in (instance, f"{instance}-seed0")
            and r["patrollers"] == str(patrollers)
        ]
    strategies: dict[str, dict[str, dict]] = {}
    for r in cells:
        strategies.setdefault(r["strategy"], {})[r["attacker"].upper()] = r
    rows = {name: summarize(got) for name, got in strategies.items()}
    if not rows:
        raise SystemExit(f"{path}: no rows of {instance} with {patrollers} patrollers")
    return rows


def verdict(team: dict[str, float], baselines: dict[str, dict[str, float]]) -> dict:
    """Ahead of the best baseline on how many of the six and on the mean; the worst idleness
    over Cyclic's."""
    best = {k: max(b[k] for b in baselines.values()) for k in (*SIX, "mean")}
    ahead = [m for m in SIX if team[m] > best[m]]
    cyclic = baselines.get("Cyclic", {}).get("worst_idleness", float("nan"))
    ratio = team["worst_idleness"] / cyclic
    return {
        "ahead_on": ahead,
        "ahead_on_mean": team["mean"] > best["mean"],
        "idleness_over_cyclic": ratio,
        "met": len(ahead) >= 5 and team["mean"] > best["mean"] and ratio <= 1.2,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--label", default="")
    ap.add_argument("--baseline", action="append", default=[], metavar="NAME=FILE")
    ap.add_argument("--team", action="append", default=[], metavar="NAME=FILE")
    ap.add_argument("--table", help="a reproduce teams CSV: its baselines instead of --baseline")
    ap.add_argument("--instance", help="with --table: the instance")
    ap.add_argument("--patrollers", type=int, help="with --table: the team size")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.table and (args.instance is None or args.patrollers is None):
        ap.error("--table needs --instance and --patrollers")
    baselines = dict(b.split("=", 1) for b in args.baseline)
    teams = dict(t.split("=", 1) for t in args.team)
    rows = {name: row(f) for name, f in {**baselines, **teams}.items()}
    if args.table:
        rows = {**table_rows(args.table, args.instance, args.patrollers), **rows}
    base_rows = {n: r for n, r in rows.items() if n not in teams}
    verdicts = {n: verdict(rows[n], base_rows) for n in teams}
    if args.json:
        print(json.dumps({"rows": rows, "verdicts": verdicts}, indent=1))
        return
    cols = [*SIX, "mean"]
    top = {c: max(r[c] for r in rows.values()) for c in cols}
    head = [args.label, *SIX, "mean over the six", "worst idleness, no attacker"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    cyclic = base_rows.get("Cyclic", {}).get("worst_idleness", float("nan"))
    for name, r in rows.items():
        vals = [f"**{r[c]:.1f}**" if r[c] == top[c] else f"{r[c]:.1f}" for c in cols]
        idle = r["worst_idleness"]
        idle_txt = "" if idle != idle else f"{idle:.1f}"
        if name in teams and idle == idle:
            idle_txt += f" ({idle / cyclic:.2f}x)"
        print(f"| {name} | " + " | ".join(vals) + f" | {idle_txt} |")
    for name, v in verdicts.items():
        print(
            f"\n{name}: ahead of the best baseline on {len(v['ahead_on'])} of 6 "
            f"({', '.join(v['ahead_on']) or 'none'}), on the mean: {v['ahead_on_mean']}; worst "
            f"idleness {v['idleness_over_cyclic']:.2f}x Cyclic's; bar met: {v['met']}"
        )


if __name__ == "__main__":
    main()
