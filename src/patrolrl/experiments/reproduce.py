"""The paper's experiments, one module each over a shared stage runner (:mod:`.stages`):

- :mod:`.table1`: Table I and II with Fig. 2, the DR variants, the patrollers beyond the
  paper and the best-response column (:func:`reproduce_table1`);
- :mod:`.ablation`: the state ablation, Fig. 3 and 4 (:func:`reproduce_ablation`);
- :mod:`.tables`: the tables' CSV and Markdown.

This module gathers their entry points and constants, for the CLI and the scripts.
"""

from __future__ import annotations

from patrolrl.experiments.ablation import ABLATIONS, reproduce_ablation
from patrolrl.experiments.table1 import (
    BEYOND_PAPER,
    DR_VARIANTS,
    PAPER_MIP,
    RECOMMENDED_DR,
    reproduce_one,
    reproduce_table1,
)
from patrolrl.experiments.tables import MODELS, WITH_BR

__all__ = [
    "ABLATIONS",
    "BEYOND_PAPER",
    "DR_VARIANTS",
    "MODELS",
    "PAPER_MIP",
    "RECOMMENDED_DR",
    "WITH_BR",
    "reproduce_ablation",
    "reproduce_one",
    "reproduce_table1",
]
