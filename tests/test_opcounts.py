"""Operation counts (CasADi n_instructions) of the Panda functions stay under the committed ceilings.

Not a timing test: counts are deterministic. The ceilings live in bench/opcount_targets.json
(measured counts plus a little headroom); issue 8's hard target, alpha + decoupling ≤ 15,000 for
the elastic Panda, is there too.
"""

from __future__ import annotations

import json

import pytest
from conftest import ROOT, built

TARGETS = json.loads((ROOT / "bench" / "opcount_targets.json").read_text())
MODELS = sorted(k for k in TARGETS if not k.startswith("_") and k != "sums")


@pytest.mark.parametrize("name", MODELS)
def test_operation_counts_under_targets(name):
    model = built(ROOT / "models" / f"{name}.yaml")
    counts = {g.name: g.function.n_instructions() for g in model.functions}
    assert set(TARGETS[name]) <= set(counts), f"functions missing: {set(TARGETS[name]) - set(counts)}"
    over = {f: (counts[f], limit) for f, limit in TARGETS[name].items() if counts[f] > limit}
    assert not over, f"{name}: operation counts over target (count, target): {over}"
    for expression, limit in TARGETS["sums"].get(name, {}).items():
        total = sum(counts[f] for f in expression.split("+"))
        assert total <= limit, f"{name}: {expression} = {total} > {limit}"
