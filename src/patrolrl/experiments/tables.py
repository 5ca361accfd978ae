"""Table rendering for the experiments: CSV and Markdown tables of mean returns (best of each
column in bold), the normalized table, Table II (average, worst case, min normalized, vs BR,
the unseen suite's columns), and Table I across instances (:func:`summarize`)."""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from patrolrl.fileio import atomic_write_text

MODELS = ("MIA", "AIA", "MISA", "SIA", "MVA", "PA")


# Table I's last column: the return against a best-response attacker trained against the row
# (``patrolrl exploit``), the lower bound on the row's exploitability.
WITH_BR = (*MODELS, "BR")


def table_csv(
    rows: dict[str, list[float]], header: str = "patroller", columns: Sequence[str] = MODELS
) -> str:
    """A CSV table (a name with a comma, such as a family member's, is quoted)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([header, *columns])
    for name, vals in rows.items():
        writer.writerow([name] + [f"{v:.4f}" for v in vals])
    return buf.getvalue()


def normalize_by_specialists(means: dict[str, list[float]]) -> dict[str, list[float]]:
    """Each cell divided by the best specialist (``PPO-<MODEL>`` row) of its column."""
    spec = np.array([v for n, v in means.items() if n.startswith("PPO-")])
    best = np.maximum(spec.max(axis=0), 1e-9)
    return {n: (np.asarray(v) / best).tolist() for n, v in means.items()}


def _md_header(columns: Sequence[str]) -> list[str]:
    return ["| patroller | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]


def table_md(
    rows: dict[str, list[float]],
    errs: dict[str, list[float]] | None = None,
    digits: int = 1,
    columns: Sequence[str] = MODELS,
    bold: bool = True,
) -> str:
    """A markdown table of ``rows`` (with ``± errs``), each column's best in bold (unless
    ``bold`` is false: a table of ratios across instances has no best)."""
    names = list(rows)
    if not names:  # nothing sampled: the header alone
        return "\n".join(_md_header(columns)) + "\n"
    table = np.array([rows[n] for n in names])
    best = table.max(axis=0)
    out = _md_header(columns)
    for i, name in enumerate(names):
        cells = []
        for j in range(len(columns)):
            text = f"{table[i, j]:.{digits}f}"
            if errs is not None:
                text += f" ± {errs[name][j]:.{digits}f}"
            cells.append(f"**{text}**" if bold and table[i, j] == best[j] else text)
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def table2(
    rows: dict[str, list[float]],
    normalized: dict[str, list[float]],
    br: dict[str, float] | None,
    unseen: dict[str, dict[str, float]] | None = None,
) -> tuple[str, str]:
    """Table II as (CSV, Markdown); without the ``vs BR`` column where ``br`` is None, and
    with the unseen suite's normalized mean and min (``{row: {"unseen_mean", "unseen_min"}}``,
    :func:`patrolrl.experiments.unseen.unseen_summary`) where ``unseen`` is given."""
    with_br, with_unseen = br is not None, unseen is not None
    csv_lines = [
        "patroller,average,worst_case,worst_attacker,min_normalized"
        + ",vs_br" * with_br
        + ",unseen_mean,unseen_min" * with_unseen
    ]
    md = [
        "| patroller | average | worst case (attacker) | min normalized |"
        + " vs BR |" * with_br
        + " unseen mean | unseen min |" * with_unseen,
        "|---|---|---|---|" + "---|" * with_br + "---|---|" * with_unseen,
    ]
    avgs = {n: float(np.mean(v)) for n, v in rows.items()}
    worsts = {n: float(np.min(v)) for n, v in rows.items()}
    mins = {n: float(np.min(v)) for n, v in normalized.items()}
    best_avg, best_worst, best_min = max(avgs.values()), max(worsts.values()), max(mins.values())
    for n, v in rows.items():
        wa = MODELS[int(np.argmin(v))]
        vs_br = f",{br[n]:.4f}" if br is not None else ""
        u = (unseen[n]["unseen_mean"], unseen[n]["unseen_min"]) if unseen is not None else ()
        csv_u = "".join(f",{x:.4f}" for x in u)
        csv_lines.append(f"{n},{avgs[n]:.4f},{worsts[n]:.4f},{wa},{mins[n]:.4f}{vs_br}{csv_u}")
        a = f"**{avgs[n]:.1f}**" if avgs[n] == best_avg else f"{avgs[n]:.1f}"
        w = f"**{worsts[n]:.1f}**" if worsts[n] == best_worst else f"{worsts[n]:.1f}"
        m = f"**{mins[n]:.2f}**" if mins[n] == best_min else f"{mins[n]:.2f}"
        md.append(
            f"| {n} | {a} | {w} ({wa}) | {m} |"
            + (f" {br[n]:.2f} |" if br else "")
            + "".join(f" {x:.2f} |" for x in u)
        )
    return "\n".join(csv_lines) + "\n", "\n".join(md) + "\n"


def summarize(out: Path, results: dict[int, dict[str, Any]], seeds: Sequence[int]) -> None:
    """Table I as mean ± sd of each cell across instances (``table1_mean.csv``, ``_sd.csv``),
    and ``table1_summary.md`` with Table II's columns across instances."""
    names = list(results[seeds[0]]["means"])
    stack = {n: np.array([results[s]["means"][n] for s in seeds]) for n in names}
    mean = {n: stack[n].mean(0).tolist() for n in names}
    sd = {n: stack[n].std(0, ddof=1).tolist() for n in names}
    atomic_write_text(out / "table1_mean.csv", table_csv(mean))
    atomic_write_text(out / "table1_sd.csv", table_csv(sd))
    md = [f"Mean ± sd across instance seeds {', '.join(map(str, seeds))}.", "", table_md(mean, sd)]
    avg = {n: [float(stack[n].mean(1).mean()), float(stack[n].mean(1).std(ddof=1))] for n in names}
    norm = {s: normalize_by_specialists(results[s]["means"]) for s in seeds}
    min_norm = {n: np.array([min(norm[s][n]) for s in seeds]) for n in names}
    md += [
        "",
        "Average and worst case over the six attackers, and the smallest cell divided by the best"
        " specialist of its column (min normalized), as mean ± sd across instances; then the"
        " worst case on each instance.",
        "",
        "| patroller | average | worst case | min normalized | worst case per instance ("
        + ", ".join(f"seed {s}" for s in seeds)
        + ") |",
        "|---|---|---|---|---|",
    ]
    worsts = {n: stack[n].min(1) for n in names}  # (instances,): each instance's worst case
    best_worst = np.max([worsts[n] for n in names], axis=0)
    for n in names:
        per = [
            f"**{w:.1f}**" if w == b else f"{w:.1f}"
            for w, b in zip(worsts[n], best_worst, strict=True)
        ]
        md.append(
            f"| {n} | {avg[n][0]:.1f} ± {avg[n][1]:.1f} "
            f"| {worsts[n].mean():.1f} ± {worsts[n].std(ddof=1):.1f} "
            f"| {min_norm[n].mean():.2f} ± {min_norm[n].std(ddof=1):.2f} | {' / '.join(per)} |"
        )
    atomic_write_text(out / "table1_summary.md", "\n".join(md) + "\n")
