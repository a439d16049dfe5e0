"""The DQN-vs-Double-DQN study from run folders: per-seed values, means with 95 % CIs, tests.

Reads only run folders (``config.json``, ``episodes.csv``, the sweep's ``eval.json`` /
``qbias.json``, ``sweep_job.json``). Per run: ``final_success``, ``reward_last`` / ``reward_all``,
``greedy_success``, ``overestimation`` (max Q - the discounted return collected) and
``overestimation_ended``; per cell mean and 95 % t interval; per (variant, stage) Double DQN
minus DQN with Welch, Mann-Whitney (scipy) and seed-paired tests. Definitions:
docs/training.md, "Module notes"."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tb3nav.training.plots import RunCurves, load_run, plot_runs, save_figure

METRICS = ("final_success", "greedy_success", "reward_last", "reward_all", "overestimation", "overestimation_ended")
LABELS = {
    "final_success": "training success, last episodes",
    "greedy_success": "greedy eval success",
    "reward_last": "total reward / episode, last episodes",
    "reward_all": "total reward / episode, all episodes",
    "overestimation": "max-Q minus realised return (greedy)",
    "overestimation_ended": "same, episodes ending in goal/collision",
}
TARGET_NAMES = {"double": "Double DQN", "dqn": "DQN"}


@dataclass
class RunRecord:
    """One run's identity and metrics (NaN where a file is missing)."""

    name: str
    variant: str
    stage: int
    target: str
    seed: int
    episodes: int
    finished: bool
    metrics: dict[str, float] = field(default_factory=dict)
    curves: RunCurves | None = None


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def load_record(folder: Path, last: int = 100) -> RunRecord:
    """A run folder -> RunRecord (ValueError if it is not a run)."""
    curves = load_run(folder)
    job = _read_json(folder / "sweep_job.json") or {}
    s = curves.series
    n = curves.episodes
    ev = _read_json(folder / "eval.json") or {}
    qb = _read_json(folder / "qbias.json") or {}
    tail = slice(max(0, n - last), n)
    m = {
        "final_success": float(s["success"][tail].mean()) if n else math.nan,
        "reward_last": float(s["total_reward"][tail].mean()) if n else math.nan,
        "reward_all": float(s["total_reward"].mean()) if n else math.nan,
        "greedy_success": float(ev.get("success_rate", math.nan)),
        "overestimation": float(qb.get("bias", math.nan)),
        "overestimation_ended": float(qb.get("bias_ended", math.nan)),
    }
    return RunRecord(folder.name, str(job.get("variant", "")), curves.stage, curves.target, curves.seed, n,
                     (folder / "final.pt").exists(), m, curves)


def collect(root: str | Path, last: int = 100) -> list[RunRecord]:
    """Every run folder directly under ``root`` (folders that are not runs are skipped)."""
    out = []
    for d in sorted(Path(root).iterdir()):
        if d.is_dir() and (d / "config.json").exists() and (d / "episodes.csv").exists():
            try:
                out.append(load_record(d, last))
            except (ValueError, KeyError, OSError):
                continue
    return out


def mean_ci(values: list[float], level: float = 0.95) -> dict[str, Any]:
    """Mean and two-sided t confidence interval of finite ``values`` (NaNs dropped)."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=np.float64)
    n = len(v)
    if n == 0:
        return {"n": 0, "mean": math.nan, "sd": math.nan, "ci95": [math.nan, math.nan]}
    mean = float(v.mean())
    if n == 1:
        return {"n": 1, "mean": mean, "sd": math.nan, "ci95": [math.nan, math.nan]}
    sd = float(v.std(ddof=1))
    half = _t_quantile(0.5 + level / 2, n - 1) * sd / math.sqrt(n)
    return {"n": n, "mean": mean, "sd": sd, "ci95": [mean - half, mean + half]}


def _t_quantile(q: float, df: float) -> float:
    try:
        from scipy import stats

        return float(stats.t.ppf(q, df))
    except ImportError:
        return 1.959963984540054  # normal approximation


def compare(a: list[float], b: list[float]) -> dict[str, Any]:
    """``a`` minus ``b``: difference of means, Welch's t-test, Mann-Whitney U (two-sided)."""
    x = np.asarray([v for v in a if math.isfinite(v)], dtype=np.float64)
    y = np.asarray([v for v in b if math.isfinite(v)], dtype=np.float64)
    out: dict[str, Any] = {"n_a": len(x), "n_b": len(y),
                           "diff": float(x.mean() - y.mean()) if len(x) and len(y) else math.nan}
    if len(x) < 2 or len(y) < 2:
        out.update(welch_t=math.nan, welch_p=math.nan, mannwhitney_u=math.nan, mannwhitney_p=math.nan,
                   note="fewer than 2 seeds in a group")
        return out
    va, vb = x.var(ddof=1) / len(x), y.var(ddof=1) / len(y)
    if va + vb == 0:
        out.update(welch_t=math.nan, welch_p=1.0 if out["diff"] == 0 else 0.0, note="no variance in either group")
    try:
        from scipy import stats

        if va + vb > 0:
            w = stats.ttest_ind(x, y, equal_var=False)
            out.update(welch_t=float(w.statistic), welch_p=float(w.pvalue))
        u = stats.mannwhitneyu(x, y, alternative="two-sided")
        out.update(mannwhitney_u=float(u.statistic), mannwhitney_p=float(u.pvalue))
    except ImportError:
        if va + vb > 0:
            t = (x.mean() - y.mean()) / math.sqrt(va + vb)
            out.update(welch_t=float(t), welch_p=float(math.erfc(abs(t) / math.sqrt(2))),
                       note="scipy missing: normal approximation, no Mann-Whitney test")
        out.update(mannwhitney_u=math.nan, mannwhitney_p=math.nan)
    return out


def compare_paired(a: dict[int, float], b: dict[int, float]) -> dict[str, Any]:
    """Seed-paired ``a - b`` (the two rules share a seed's RNG streams and, in the ``paper``
    preset, their first 2000 steps exactly): mean difference, paired t-test, Wilcoxon signed-rank."""
    seeds = sorted(s for s in set(a) & set(b) if math.isfinite(a[s]) and math.isfinite(b[s]))
    d = np.array([a[s] - b[s] for s in seeds], dtype=np.float64)
    out: dict[str, Any] = {"seeds": seeds, "per_seed_diff": d.tolist(), **mean_ci(d.tolist()),
                           "paired_t_p": math.nan, "wilcoxon_p": math.nan}
    if len(d) < 2 or not np.any(d):
        return out
    try:
        from scipy import stats

        if d.std(ddof=1) > 0:
            out["paired_t_p"] = float(stats.ttest_1samp(d, 0.0).pvalue)
        out["wilcoxon_p"] = float(stats.wilcoxon(d).pvalue)
    except ImportError:
        pass
    except ValueError:  # wilcoxon: all differences zero
        pass
    return out


def holm(pvalues: list[float | None]) -> list[float | None]:
    """Holm-Bonferroni adjusted p-values of one family of tests (same order; a missing or NaN p
    stays None and is not counted): the k-th smallest of m becomes max over j <= k of
    min(1, (m - j + 1) p_(j)). Controls the family-wise error rate at any alpha."""
    idx = [i for i, p in enumerate(pvalues) if p is not None and math.isfinite(p)]
    order = sorted(idx, key=lambda i: pvalues[i])
    out: list[float | None] = [None] * len(pvalues)
    running, m = 0.0, len(order)
    for k, i in enumerate(order):
        running = max(running, min(1.0, (m - k) * float(pvalues[i])))
        out[i] = running
    return out


def summarize_records(records: list[RunRecord]) -> dict[str, Any]:
    """{"cells": [...], "comparisons": [...], "unfinished": [...]} (JSON-ready; NaN -> null by
    :func:`write_summary`). Only finished runs (``final.pt``) enter the cells and tests; a run
    still training (or cut off) is listed under ``unfinished`` with its episode count."""
    cells: dict[tuple[str, int, str], list[RunRecord]] = {}
    for r in records:
        if not r.finished:
            continue
        cells.setdefault((r.variant, r.stage, r.target), []).append(r)
    out_cells = []
    for (variant, stage, target), rs in sorted(cells.items()):
        rs = sorted(rs, key=lambda r: r.seed)
        cell = {"variant": variant, "stage": stage, "target": target, "seeds": [r.seed for r in rs],
                "episodes": [r.episodes for r in rs], "finished": [r.finished for r in rs], "metrics": {}}
        for m in METRICS:
            per = [r.metrics.get(m, math.nan) for r in rs]
            cell["metrics"][m] = {"per_seed": per, **mean_ci(per)}
        out_cells.append(cell)
    comps = []
    for variant, stage in sorted({(v, s) for v, s, _ in cells}):
        a, b = cells.get((variant, stage, "double")), cells.get((variant, stage, "dqn"))
        if not a or not b:
            continue
        comps.append({"variant": variant, "stage": stage, "a": "double", "b": "dqn", "metrics": {
            m: {**compare([r.metrics.get(m, math.nan) for r in a], [r.metrics.get(m, math.nan) for r in b]),
                "paired": compare_paired({r.seed: r.metrics.get(m, math.nan) for r in a},
                                         {r.seed: r.metrics.get(m, math.nan) for r in b})}
            for m in METRICS}})
    unfinished = [{"name": r.name, "episodes": r.episodes} for r in sorted(records, key=lambda r: r.name)
                  if not r.finished]
    return {"cells": out_cells, "comparisons": comps, "unfinished": unfinished}


def _clean(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def plot_metrics(records: list[RunRecord], out: str | Path, title: str) -> Path:
    """Per metric a panel: every seed as a dot, the mean with its 95 % CI, per target."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    targets = sorted({r.target for r in records})
    fig, axes = plt.subplots(1, len(METRICS), figsize=(3.0 * len(METRICS), 3.4), squeeze=False)
    colors = {"double": "tab:blue", "dqn": "tab:red"}
    for ax, m in zip(axes[0], METRICS):
        for i, t in enumerate(targets):
            v = [r.metrics.get(m, math.nan) for r in records if r.target == t]
            v = [x for x in v if math.isfinite(x)]
            if not v:
                continue
            jitter = np.linspace(-0.12, 0.12, len(v)) if len(v) > 1 else np.zeros(1)
            ax.scatter(i + jitter, v, s=18, color=colors.get(t), alpha=0.7)
            s = mean_ci(v)
            lo, hi = s["ci95"]
            if math.isfinite(lo):
                ax.errorbar([i + 0.3], [s["mean"]], yerr=[[s["mean"] - lo], [hi - s["mean"]]], fmt="o",
                            color="k", capsize=4)
            else:
                ax.plot([i + 0.3], [s["mean"]], "ko")
        ax.set_xticks(range(len(targets)), [TARGET_NAMES.get(t, t) for t in targets], fontsize=8)
        ax.set_xlim(-0.5, len(targets) - 0.2)
        ax.set_title(LABELS[m], fontsize=8)
        ax.grid(alpha=0.3)
        if m == "overestimation":
            ax.axhline(0.0, color="gray", lw=0.8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, out)


def build_summary(root: str | Path, img: str | Path | None = None, last: int = 100, window: int = 50,
                  prefix: str = "sweep") -> dict[str, Any]:
    """Summary of every finished run under ``root``: ``root/summary.json`` and, per (variant, stage),
    ``IMG/<prefix>[_<variant>]_stage<S>_curves.png`` (learning curves) and ``..._seeds.png``
    (per-seed metrics). ``img`` defaults to ``root``. Returns the summary dict."""
    root = Path(root)
    img = Path(img) if img is not None else root
    records = collect(root, last)
    summary = summarize_records(records)
    records = [r for r in records if r.finished]
    summary["last_episodes"] = last
    summary["root"] = str(root)
    figures = []
    for variant, stage in sorted({(r.variant, r.stage) for r in records}):
        rs = [r for r in records if r.variant == variant and r.stage == stage]
        tag = f"{prefix}_{variant}_stage{stage}" if variant else f"{prefix}_stage{stage}"
        label = f"stage {stage}{', ' + variant if variant else ''}"
        curves = [r.curves for r in rs if r.curves is not None and r.episodes]
        if curves:
            figures.append(str(plot_runs(curves, img / f"{tag}_curves.png", ("reward", "success", "maxq"),
                                         window=window, title=f"{label}: DQN vs Double DQN (mean, min-max over seeds)")))
        figures.append(str(plot_metrics(rs, img / f"{tag}_seeds.png", f"{label}: per seed, mean and 95 % CI")))
    summary["figures"] = figures
    write_summary(root / "summary.json", summary)
    return summary


def write_summary(path: str | Path, summary: dict[str, Any]) -> Path:
    path = Path(path)
    path.write_text(json.dumps(_clean(summary), indent=2) + "\n")
    return path


def format_table(summary: dict[str, Any]) -> str:
    """A markdown table of the cells and the comparisons (for the terminal and docs)."""
    lines = ["| variant | stage | target | seeds | " + " | ".join(METRICS) + " |",
             "|---|---|---|---|" + "---|" * len(METRICS)]

    def fmt(d: dict) -> str:
        if d.get("mean") is None or not math.isfinite(d["mean"]):
            return "-"
        lo, hi = d["ci95"]
        ci = f" [{lo:.3g}, {hi:.3g}]" if lo is not None and math.isfinite(lo) else ""
        return f"{d['mean']:.3g}{ci}"

    for c in summary["cells"]:
        lines.append(f"| {c['variant'] or '-'} | {c['stage']} | {c['target']} | {len(c['seeds'])} | "
                     + " | ".join(fmt(c["metrics"][m]) for m in METRICS) + " |")
    lines += ["", "| variant | stage | metric | Double - DQN (mean, 95 % CI of the seed-paired differences) | Welch p | "
              "Welch p, Holm | Mann-Whitney p | paired t p | paired t p, Holm | Wilcoxon p |",
              "|---|---|---|---|---|---|---|---|---|---|"]

    def num(x):
        return "-" if x is None or not math.isfinite(x) else f"{x:.3g}"

    rows = [(comp, m, comp["metrics"][m]) for comp in summary["comparisons"] for m in METRICS]
    # one family per test: every (variant, stage, metric) comparison of the summary
    welch_holm = holm([d.get("welch_p") for *_, d in rows])
    paired_holm = holm([d.get("paired", {}).get("paired_t_p") for *_, d in rows])
    for (comp, m, d), wh, ph in zip(rows, welch_holm, paired_holm):
        pr = d.get("paired", {})
        ci = pr.get("ci95") or [None, None]
        paired = f" ([{num(ci[0])}, {num(ci[1])}], {len(pr.get('seeds', []))} pairs)" if pr else ""
        lines.append(f"| {comp['variant'] or '-'} | {comp['stage']} | {m} | {num(d['diff'])}{paired} | "
                     f"{num(d.get('welch_p'))} | {num(wh)} | {num(d.get('mannwhitney_p'))} | "
                     f"{num(pr.get('paired_t_p'))} | {num(ph)} | {num(pr.get('wilcoxon_p'))} |")
    if summary.get("unfinished"):
        lines += ["", "Not in the statistics (unfinished): "
                  + ", ".join(f"{u['name']} ({u['episodes']} episodes)" for u in summary["unfinished"])]
    return "\n".join(lines)


def format_per_seed(summary: dict[str, Any], metrics: tuple[str, ...] = METRICS) -> str:
    """A markdown table with one row per (cell, seed): every metric's per-seed value."""
    lines = ["| variant | stage | target | seed | episodes | " + " | ".join(metrics) + " |",
             "|---|---|---|---|---|" + "---|" * len(metrics)]
    for c in summary["cells"]:
        for i, seed in enumerate(c["seeds"]):
            vals = []
            for m in metrics:
                v = c["metrics"][m]["per_seed"][i]
                vals.append("-" if v is None or not math.isfinite(v) else f"{v:.3g}")
            lines.append(f"| {c['variant'] or '-'} | {c['stage']} | {c['target']} | {seed} | {c['episodes'][i]} | "
                         + " | ".join(vals) + " |")
    return "\n".join(lines)
