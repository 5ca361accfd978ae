"""Table rendering for the experiments: CSV and Markdown tables of mean returns (best of each
column in bold), the normalized table, and Table II (average, worst case, min normalized,
vs BR)."""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence

import numpy as np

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
) -> str:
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
            cells.append(f"**{text}**" if table[i, j] == best[j] else text)
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def table2(
    rows: dict[str, list[float]],
    normalized: dict[str, list[float]],
    br: dict[str, float] | None,
) -> tuple[str, str]:
    """Table II as (CSV, Markdown); without the ``vs BR`` column where ``br`` is None."""
    with_br = br is not None
    csv_lines = ["patroller,average,worst_case,worst_attacker,min_normalized" + ",vs_br" * with_br]
    md = [
        "| patroller | average | worst case (attacker) | min normalized |" + " vs BR |" * with_br,
        "|---|---|---|---|" + "---|" * with_br,
    ]
    avgs = {n: float(np.mean(v)) for n, v in rows.items()}
    worsts = {n: float(np.min(v)) for n, v in rows.items()}
    mins = {n: float(np.min(v)) for n, v in normalized.items()}
    best_avg, best_worst, best_min = max(avgs.values()), max(worsts.values()), max(mins.values())
    for n, v in rows.items():
        wa = MODELS[int(np.argmin(v))]
        vs_br = f",{br[n]:.4f}" if br is not None else ""
        csv_lines.append(f"{n},{avgs[n]:.4f},{worsts[n]:.4f},{wa},{mins[n]:.4f}{vs_br}")
        a = f"**{avgs[n]:.1f}**" if avgs[n] == best_avg else f"{avgs[n]:.1f}"
        w = f"**{worsts[n]:.1f}**" if worsts[n] == best_worst else f"{worsts[n]:.1f}"
        m = f"**{mins[n]:.2f}**" if mins[n] == best_min else f"{mins[n]:.2f}"
        md.append(f"| {n} | {a} | {w} ({wa}) | {m} |" + (f" {br[n]:.2f} |" if br else ""))
    return "\n".join(csv_lines) + "\n", "\n".join(md) + "\n"
