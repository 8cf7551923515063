"""Sweep figures from a made-up table: every kind is drawn, as PNG and PDF."""

import numpy as np
import pandas as pd

from kinrefine.analysis.sweep_plots import plot_sweep
from kinrefine.analysis.sweep_spec import spec_from_document
from kinrefine.analysis.sweep_summary import summarize


def test_success_heat_map_and_distribution_are_drawn(tmp_path):
    spec = spec_from_document(
        {
            "scenario": "point",
            "factors": {"learning_fraction": [0.5, 1.0], "gamma": [1.0, 2.0, 3.0]},
            "seeds": 2,
            "metrics": ["passes.-1.position_rms_m"],
        },
        "study.yaml",
    )
    generator = np.random.default_rng(0)
    rows = [
        {
            "run_id": run.run_id,
            "run_index": run.index,
            **run.factors,
            "seed": run.seed,
            "status": "ok" if run.index % 5 else "diverged",
            "success": bool(run.index % 3),
            "metrics.passes.-1.position_rms_m": generator.uniform(1e-3, 3e-3),
        }
        for run in spec.runs
    ]
    table = pd.DataFrame(rows)
    summary = summarize(spec, table)
    levels = summary["factors"]["gamma"]
    assert [(e["level"], e["runs"]) for e in levels] == [
        ("1", 4),
        ("2", 4),
        ("3", 4),
    ]
    # Runs 0, 3, 6, 9 fail: at gamma = 1 (runs 0, 1, 6, 7) that is 0 and 6.
    assert levels[0]["successes"] == 2
    written = plot_sweep(spec, table, summary, tmp_path)
    names = sorted(path.name for path in written)
    assert names == sorted(
        f"{stem}.{suffix}"
        for stem in (
            "success_learning_fraction",
            "success_gamma",
            "success_learning_fraction_gamma",
            "distribution_passes_-1_position_rms_m",
        )
        for suffix in ("png", "pdf")
    )
    assert all(path.stat().st_size > 1000 for path in written)
