"""A sweep's summary: success rates (Wilson intervals), metric means (t intervals).

:func:`summarize` reads a sweep's table (one row a run, :mod:`.sweep`) and
gives, as a JSON-ready dict:

* ``success``: over all runs, the success rate and its 95 % Wilson score
  interval (:func:`wilson_interval`), which stays inside [0, 1] and keeps
  its coverage at rates near 0 or 1 and at a few runs, where the normal
  approximation's interval does neither;
* ``factors``: the same for each level of each factor (a random factor's
  draws binned into :data:`RANDOM_BINS` equal-width bins);
* ``metrics``: for each of the spec's numeric metrics, over the runs that
  completed, the mean and its 95 % interval from Student's t
  (:func:`mean_interval`), overall and at each factor level;
* ``statuses``: how many runs ended each way.

Failed runs (error, diverged, timeout, worker-lost) count as failures in
the success rates; they have no metrics, so metric means are over the
completed runs only (``runs`` gives their number).
:func:`format_markdown` writes the summary as markdown tables.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
RANDOM_BINS = 4


def wilson_interval(successes: int, runs: int, confidence: float = CONFIDENCE):
    """Wilson score interval (low, high) of a proportion ``successes / runs``.

    (p + z^2/2n +- z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n), z the
    two-sided normal quantile of ``confidence``; (nan, nan) for no runs.
    """
    if runs == 0:
        return (math.nan, math.nan)
    if not 0 <= successes <= runs:
        raise ValueError(f"successes must be in [0, {runs}], got {successes}")
    z = stats.norm.ppf(0.5 + confidence / 2.0)
    p = successes / runs
    denominator = 1.0 + z * z / runs
    centre = (p + z * z / (2.0 * runs)) / denominator
    half = z * math.sqrt(p * (1.0 - p) / runs + z * z / (4.0 * runs * runs))
    half /= denominator
    # At no successes (all successes) the bound is 0 (1) exactly, but the
    # difference of two equal floats leaves ~1e-17 of round-off, which
    # puts the proportion outside its own interval.
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == runs else min(1.0, centre + half)
    return (low, high)


def mean_interval(values, confidence: float = CONFIDENCE):
    """(mean, low, high): the mean of ``values`` and its t-based interval,
    mean +- t_{n-1} s / sqrt(n); the bounds are nan below two values."""
    values = np.asarray(values, dtype=float)
    n = values.size
    if n == 0:
        return (math.nan, math.nan, math.nan)
    mean = float(values.mean())
    if n < 2:
        return (mean, math.nan, math.nan)
    half = stats.t.ppf(0.5 + confidence / 2.0, n - 1) * values.std(ddof=1)
    half /= math.sqrt(n)
    return (mean, mean - float(half), mean + float(half))


def factor_levels(table, factor) -> list[tuple[str, np.ndarray]]:
    """(label, row mask) of each level of ``factor`` in ``table``."""
    column = table[factor.name]
    if factor.random is not None:
        values = column.to_numpy(dtype=float)
        edges = np.linspace(values.min(), values.max(), RANDOM_BINS + 1)
        index = np.clip(np.digitize(values, edges[1:-1]), 0, RANDOM_BINS - 1)
        return [
            (f"[{edges[b]:.4g}, {edges[b + 1]:.4g}]", index == b)
            for b in range(RANDOM_BINS)
            if np.any(index == b)
        ]
    if column.dtype.kind == "f":
        # 0.30000000000000004 of a linspace reads 0.3; six digits keep the
        # levels of any grid a spec writes apart.
        labels = np.array([f"{value:.6g}" for value in column])
    else:
        labels = column.astype(str).to_numpy()
    ordered = list(dict.fromkeys(labels))
    return [(label, labels == label) for label in ordered]


def summarize(spec, table) -> dict:
    """The summary (module docstring) of ``table``'s rows of ``spec``'s runs."""
    ids = {run.run_id for run in spec.runs}
    table = table[table["run_id"].isin(ids)].reset_index(drop=True)
    success = table["success"].to_numpy(dtype=bool)
    completed = (table["status"] == "ok").to_numpy()
    numeric = [
        name
        for name in spec.metrics
        if f"metrics.{name}" in table and table[f"metrics.{name}"].dtype.kind in "fiu"
    ]

    def block(mask):
        k, n = int(success[mask].sum()), int(mask.sum())
        low, high = wilson_interval(k, n)
        rate = k / n if n else math.nan
        return {"runs": n, "successes": k, "rate": rate, "interval": [low, high]}

    def means(mask):
        out = {}
        for name in numeric:
            values = table.loc[mask & completed, f"metrics.{name}"].dropna()
            mean, low, high = mean_interval(values.to_numpy(dtype=float))
            out[name] = {
                "runs": int(values.size),
                "mean": mean,
                "interval": [low, high],
            }
        return out

    everything = np.ones(len(table), dtype=bool)
    summary = {
        "spec": str(spec.path),
        "description": spec.description,
        "runs_in_spec": len(spec.runs),
        "runs": len(table),
        "confidence": CONFIDENCE,
        "statuses": {k: int(v) for k, v in table["status"].value_counts().items()},
        "success": block(everything),
        "metrics": means(everything),
        "factors": {},
    }
    for factor in spec.factors:
        if factor.name not in table or len(table) == 0:
            continue
        summary["factors"][factor.name] = [
            {"level": label, **block(mask), "metrics": means(mask)}
            for label, mask in factor_levels(table, factor)
        ]
    return summary


def format_markdown(summary: dict) -> str:
    """The summary as markdown: success by factor level, metric means."""

    def interval(values, digits=3):
        low, high = values
        if math.isnan(low):
            return "-"
        return f"[{low:.{digits}g}, {high:.{digits}g}]"

    success = summary["success"]
    lines = [
        f"# Sweep {summary['spec']}",
        "",
        summary["description"],
        "",
        f"{summary['runs']} of {summary['runs_in_spec']} runs recorded; "
        + ", ".join(f"{k}: {v}" for k, v in sorted(summary["statuses"].items())),
        "",
        f"Success {success['successes']}/{success['runs']} = "
        f"{success['rate']:.3f}, 95 % Wilson interval "
        f"{interval(success['interval'])}.",
        "",
    ]
    for name, levels in summary["factors"].items():
        lines += [
            f"## Success by {name}",
            "",
            "| level | runs | successes | rate | 95 % Wilson |",
            "|---|---:|---:|---:|---|",
        ]
        lines += [
            f"| {e['level']} | {e['runs']} | {e['successes']} | {e['rate']:.3f} | "
            f"{interval(e['interval'])} |"
            for e in levels
        ]
        lines.append("")
    if summary["metrics"]:
        lines += [
            "## Metrics (completed runs)",
            "",
            "| metric | runs | mean | 95 % t interval |",
            "|---|---:|---:|---|",
        ]
        lines += [
            f"| {name} | {m['runs']} | {m['mean']:.4g} | {interval(m['interval'], 4)} |"
            for name, m in summary["metrics"].items()
        ]
        lines.append("")
    return "\n".join(lines)


__all__ = [
    "CONFIDENCE",
    "factor_levels",
    "format_markdown",
    "mean_interval",
    "summarize",
    "wilson_interval",
]
