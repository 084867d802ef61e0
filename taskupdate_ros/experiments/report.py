"""Experiment outputs: raw rows, per-point summary, CSV files, a Markdown table and the cost/time plots."""

from __future__ import annotations

import csv
import math
import statistics
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from taskupdate_ros.experiments.protocol import ALGOS, Protocol

SynthKey = tuple[int, int, int]                   # (simulation, robot j, m)
SynthResult = tuple[dict[str, Any], float, bool]  # (tables JSON, synthesis seconds, from the cache)

RAW_FIELDS = ["experiment", "n", "m", "sim", "scenario_seed", "token_cost", "team_cost", "optimal_cost",
              "exhaustive_cost", "token_assigned", "team_assigned", "optimal_assigned", "exhaustive_assigned",
              "exhaustive_timed_out", "exhaustive_skipped", "ratio", "team_ratio", "token_time", "team_time",
              "optimal_time", "exhaustive_time", "synth_time_sum", "synth_time_max", "synth_cached"]


def write_outputs(proto: Protocol, out: Path, synthesized: Mapping[SynthKey, SynthResult],
                  sim_out: Mapping[int, list[dict[str, Any]]], sims: Sequence[int]
                  ) -> tuple[list[dict[str, Any]], list[dict[str, Any]], list[Path]]:
    """Raw rows, summary and files (CSV, PNG, Markdown) of the given (complete) simulations.

    ``synthesized[(sim, robot j, m)]`` = (tables JSON, synthesis seconds, cached); ``sim_out[sim]`` = one
    allocation result per point."""
    raw = []
    for point_i, point in enumerate(proto.points):
        n, m = proto.team(point)
        for sim in sims:
            res = sim_out[sim][point_i]
            team = [synthesized[(sim, j, m)] for j in range(1, n + 1)]
            synth_times = [t[1] for t in team]
            row = {"experiment": proto.kind, "n": n, "m": m, "sim": sim, "scenario_seed": proto.scenario_seed(sim),
                   **res, "synth_time_sum": sum(synth_times), "synth_time_max": max(synth_times),
                   "synth_cached": int(all(t[2] for t in team))}
            for algo, col in (("token", "ratio"), ("team", "team_ratio")):
                ok = (res[f"{algo}_assigned"] == res["optimal_assigned"] and math.isfinite(res["optimal_cost"])
                      and res["optimal_cost"] > 0)
                row[col] = res[f"{algo}_cost"] / res["optimal_cost"] if ok else math.nan
            raw.append(row)
    summary = summarize(raw, proto)
    files = [write_csv(out / f"{proto.kind}_raw.csv", raw, RAW_FIELDS),
             write_csv(out / f"{proto.kind}_summary.csv", summary, list(summary[0]))]
    files += plot(summary, proto, out, len(sims))
    md = out / f"{proto.kind}_summary.md"
    md.write_text(markdown_table(summary, proto) + "\n")
    files.append(md)
    return raw, summary, files


def _stats(values: Sequence[float]) -> tuple[float, float, float]:
    vals = [v for v in values if not math.isnan(v)]
    if not vals:
        return math.nan, math.nan, math.nan
    return statistics.fmean(vals), min(vals), max(vals)


def summarize(raw: Sequence[dict[str, Any]], proto: Protocol) -> list[dict[str, Any]]:
    """Per point: mean/min/max of every cost and time, mean and worst token/optimal ratio, counts."""
    rows = []
    for point in proto.points:
        n, m = proto.team(point)
        rs = [r for r in raw if r["n"] == n and r["m"] == m]
        row: dict[str, Any] = {"n": n, "m": m, "sims": len(rs)}
        any_timeout = any(r["exhaustive_timed_out"] for r in rs)
        for algo in ALGOS:
            # the exhaustive cost only where every run finished: a mean over the easy runs would mislead
            costs = [math.nan] if algo == "exhaustive" and any_timeout else [r[f"{algo}_cost"] for r in rs]
            row[f"{algo}_cost_mean"], row[f"{algo}_cost_min"], row[f"{algo}_cost_max"] = _stats(costs)
        for algo in ALGOS:
            row[f"{algo}_time_mean"], row[f"{algo}_time_min"], row[f"{algo}_time_max"] = _stats(
                [r[f"{algo}_time"] for r in rs])
        row["synth_time_max_mean"], row["synth_time_max_min"], row["synth_time_max_max"] = _stats(
            [r["synth_time_max"] for r in rs])
        row["synth_time_sum_mean"] = _stats([r["synth_time_sum"] for r in rs])[0]
        ratio_mean, _, ratio_max = _stats([r["ratio"] for r in rs])
        row["ratio_mean"], row["ratio_worst"] = ratio_mean, ratio_max
        row["team_ratio_mean"], _, row["team_ratio_worst"] = _stats([r["team_ratio"] for r in rs])
        row["team_within_1pct"] = sum(1 for r in rs if r["team_ratio"] <= 1.01 and r["team_assigned"] == r[
            "optimal_assigned"])
        row["team_incomplete"] = sum(1 for r in rs if r["team_assigned"] < r["optimal_assigned"])
        row["token_optimal_equal"] = sum(1 for r in rs if r["ratio"] == r["ratio"] and r["ratio"] <= 1 + 1e-9)
        row["token_incomplete"] = sum(1 for r in rs if r["token_assigned"] < r["optimal_assigned"])
        row["optimal_incomplete"] = sum(1 for r in rs if r["optimal_assigned"] < m)
        row["exhaustive_timed_out"] = sum(r["exhaustive_timed_out"] for r in rs)
        row["exhaustive_skipped"] = sum(r["exhaustive_skipped"] for r in rs)
        row["exhaustive_mismatch"] = sum(1 for r in rs if not r["exhaustive_timed_out"] and (
            r["exhaustive_assigned"] != r["optimal_assigned"]
            or abs(r["exhaustive_cost"] - r["optimal_cost"]) > 1e-6 * max(1.0, abs(r["optimal_cost"]))))
        rows.append(row)
    return rows


def markdown_table(summary: Sequence[dict[str, Any]], proto: Protocol) -> str:
    """Per point: token and team ratios mean/worst, exact matches, incomplete, mean (max) time per algorithm."""
    label = "n" if proto.kind == "robots" else "m"

    def t(r: dict[str, Any], key: str) -> str:
        return f"{r[key + '_mean']:.2g} ({r[key + '_max']:.2g})"

    def x(v: float, fmt: str) -> str:
        return "-" if math.isnan(v) else format(v, fmt)

    lines = [f"| {label} | token/opt mean | worst | token = opt | token incomplete | team/opt mean | worst | "
             "team within 1% | token s | team s | optimal s | exhaustive s | exh. timed out | "
             "synthesis s (slowest robot) |",
             "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in summary:
        lines.append(f"| {r[label]} | {x(r['ratio_mean'], '.4f')} | {x(r['ratio_worst'], '.3f')} | "
                     f"{r['token_optimal_equal']}/{r['sims']} | {r['token_incomplete']} | "
                     f"{x(r['team_ratio_mean'], '.4f')} | {x(r['team_ratio_worst'], '.3f')} | "
                     f"{r['team_within_1pct']}/{r['sims']} | {t(r, 'token_time')} | {t(r, 'team_time')} | "
                     f"{t(r, 'optimal_time')} | {t(r, 'exhaustive_time')} | {r['exhaustive_timed_out']} | "
                     f"{t(r, 'synth_time_max')} |")
    return "\n".join(lines)


def write_csv(path: Path, rows: Sequence[dict[str, Any]], fields: Sequence[str]) -> Path:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(fields))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items() if k in fields})
    return path


def plot(summary: Sequence[dict[str, Any]], proto: Protocol, out: Path, sims: int | None = None) -> list[Path]:
    """``<kind>_cost.png`` and ``<kind>_time.png``: mean with min/max error bars per algorithm."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xs = [r["n"] if proto.kind == "robots" else r["m"] for r in summary]
    xlabel = "number of robots n" if proto.kind == "robots" else "number of new sub-tasks m"
    fixed = f"m = {proto.fixed} sub-tasks" if proto.kind == "robots" else f"n = {proto.fixed} robots"
    styles = {"token": ("o-", "C0"), "team": ("x-", "C4"), "optimal": ("s--", "C1"), "exhaustive": ("^:", "C2"),
              "synthesis": ("d-.", "C3")}
    files = []
    for what in ("cost", "time"):
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        series = list(ALGOS) + (["synthesis"] if what == "time" else [])
        for i, algo in enumerate(series):
            key = "synth_time_max" if algo == "synthesis" else f"{algo}_{what}"
            mean = [r[f"{key}_mean"] for r in summary]
            lo = [max(0.0, r[f"{key}_mean"] - r[f"{key}_min"]) for r in summary]
            hi = [max(0.0, r[f"{key}_max"] - r[f"{key}_mean"]) for r in summary]
            offset = (i - 1) * 0.08  # keep the error bars apart
            style, color = styles[algo]
            label = {"synthesis": "synthesis (slowest robot)", "team": "team (the default: token, then the optimum)",
                     "exhaustive": "exhaustive (time-capped)" if what == "time" else "exhaustive (no time-out)",
                     }.get(algo, algo)
            ax.errorbar([x + offset for x in xs], mean, yerr=[lo, hi], fmt=style, color=color, capsize=3,
                        markersize=4, label=label)
        ax.set_xticks(xs)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("total cost Σ Γ_i(p_i)" if what == "cost" else "computation time [s]")
        if what == "time":
            ax.set_yscale("log")
        ax.set_title(f"{'Cost' if what == 'cost' else 'Computation time'}: {fixed}, {sims or proto.sims} simulations "
                     f"per point (min/max bars)", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = out / f"{proto.kind}_{what}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        files.append(path)
    return files
