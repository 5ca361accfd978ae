"""`patrolrl reproduce dr-ablation` at a tiny budget: its scores, its outputs, its resume."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from patrolrl.cli.main import main
from patrolrl.errors import PatrolError
from patrolrl.experiments.dr_ablation import VARIANTS, AblationConfig, sees_model, summarize
from patrolrl.experiments.tables import MODELS


def test_variants_and_bounds():
    assert AblationConfig().variants == tuple(VARIANTS)
    bounds = [v for v, s in VARIANTS.items() if sees_model(s)]
    assert bounds and all(v.startswith("bound:") for v in bounds)
    with pytest.raises(PatrolError, match="unknown nope"):
        AblationConfig(variants=("belief", "nope"))


def test_summary_sorts_by_min_normalized():
    rows = [
        {"variant": "a", "sees_model": False, "mean": 4.0, "worst": 1.0, "min_normalized": 0.1},
        {"variant": "a", "sees_model": False, "mean": 6.0, "worst": 3.0, "min_normalized": 0.3},
        {"variant": "b", "sees_model": False, "mean": 1.0, "worst": 1.0, "min_normalized": 0.5},
    ]
    out = summarize(rows, ["a", "b"])
    assert [e["variant"] for e in out] == ["b", "a"]
    a = out[1]
    assert a["runs"] == 2 and a["mean"] == 5.0 and a["min_normalized"] == pytest.approx(0.2)
    assert a["mean_sd"] == pytest.approx(np.std([4.0, 6.0], ddof=1))


@pytest.mark.slow
def test_dr_ablation_cli(tmp_path, capsys):
    out = tmp_path / "abl"
    args = [
        "reproduce", "dr-ablation", "--out", str(out), "--steps", "1024",
        "--specialist-steps", "1024", "--episodes", "8", "--quick", "--no-progress",
        "--variants", "paper,bound: oracle",
    ]  # fmt: skip
    assert main(args) == 0
    assert "| variant |" in capsys.readouterr().out
    rows = list(csv.DictReader((out / "dr_ablation.csv").open()))
    assert [r["variant"] for r in rows] == ["paper", "bound: oracle"]
    cells = out / "instance_seed_0" / "cells"
    reference = {
        m: json.loads((cells / f"PPO-{m}.json").read_text())["cells"][0]["mean_return"]
        for m in MODELS
    }
    paper = {
        c["attacker"]: c["mean_return"]
        for c in json.loads((cells / "paper-seed0.json").read_text())["cells"]
    }
    expected = min(paper[m] / max(reference[m], 1e-9) for m in MODELS)
    assert float(rows[0]["min_normalized"]) == pytest.approx(expected, rel=1e-6)
    assert float(rows[0]["worst"]) == pytest.approx(min(paper.values()), rel=1e-6)
    run = json.loads((out / "run.json").read_text())
    assert run["best"] == "paper"  # the oracle is a bound, never the best
    assert (out / "curves" / "paper.png").stat().st_size > 0
    # A second run resumes: nothing is evaluated again.
    before = {p: p.stat().st_mtime for p in cells.iterdir()}
    assert main(args) == 0
    assert before == {p: p.stat().st_mtime for p in cells.iterdir()}
    assert main(["reproduce", "dr-ablation", "--out", str(out), "--seeds", "0,0"]) == 2
    assert "--seeds: give distinct seeds" in capsys.readouterr().err


def test_the_help_names_every_variant():
    import inspect

    from patrolrl.cli.reproduce_cmd import dr_ablation

    text = " ".join(inspect.getdoc(dr_ablation).split())
    assert [v for v in VARIANTS if v not in text] == []
