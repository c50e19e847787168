"""The dynamics benchmark runs and reports rates and ratios (no timing thresholds)."""

import json

from aaubot.cli import main


def test_bench_dynamics_json(capsys):
    assert main(["bench", "dynamics", "--seconds", "0.01", "--repeats", "1", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for group in ("floating_base", "pinned_toe_ssp_r"):
        assert {"crba_mass_matrix", "rnea", "aba"} <= set(doc[group])
        assert all(r["calls"] > 0 and r["calls_per_s"] > 0 for r in doc[group].values())
    assert doc["model"]["floating_base_nv"] == 25
    assert doc["linearization"]["speedup_ratio"] > 0
    assert doc["derivatives_only"]["speedup_ratio"] > 0
