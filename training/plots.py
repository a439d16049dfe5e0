"""Learning curves from run folders (``episodes.csv`` + ``config.json``), matplotlib Agg.

Runs are grouped by (stage, target rule); per group the curve is the mean across seeds of a
moving average over episodes, with a band (min..max across seeds). Metrics: total reward per
episode (the paper's Figs. 9-10), success (goal reached) per episode, and mean max-Q per
episode (the overestimation that Double DQN addresses).
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

METRICS = {
    "reward": ("total_reward", "total reward per episode"),
    "success": ("success", "success rate (goal reached)"),
    "maxq": ("mean_max_q", "mean max-Q per episode"),
    "steps": ("steps", "steps per episode"),
}


@dataclass
class RunCurves:
    """One run's per-episode series."""

    path: Path
    stage: int
    target: str
    seed: int
    preset: str
    series: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def episodes(self) -> int:
        return len(self.series.get("total_reward", ()))


def save_figure(fig, out: str | Path, dpi: int = 110) -> Path:
    """Write a matplotlib figure to ``out`` (parent folders created) and close it."""
    import matplotlib.pyplot as plt

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def load_run(path: str | Path) -> RunCurves:
    """Read a run folder; ValueError naming the file if it is not a run."""
    path = Path(path)
    cfg_path, csv_path = path / "config.json", path / "episodes.csv"
    if not cfg_path.is_file() or not csv_path.is_file():
        raise ValueError(f"run {path}: needs config.json and episodes.csv")
    from tb3nav.training.train_config import TrainConfig

    cfg = TrainConfig.from_dict(json.loads(cfg_path.read_text()))
    with csv_path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    s = {
        "total_reward": np.array([float(r["total_reward"]) for r in rows]),
        "steps": np.array([float(r["steps"]) for r in rows]),
        "mean_max_q": np.array([float(r["mean_max_q"]) for r in rows]),
        "success": np.array([1.0 if r["outcome"] == "goal" or int(r.get("goals") or 0) > 0 else 0.0 for r in rows]),
    }
    return RunCurves(path, cfg.sim.stage, cfg.target, cfg.seed, cfg.preset, s)


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average (the first points average what exists so far)."""
    x = np.asarray(x, dtype=np.float64)
    if len(x) == 0 or window <= 1:
        return x
    c = np.cumsum(np.insert(x, 0, 0.0))
    n = np.arange(1, len(x) + 1)
    lo = np.maximum(0, n - window)
    return (c[n] - c[lo]) / (n - lo)


def group_curves(runs: list[RunCurves], key: str, window: int, episodes: int | None = None) -> dict:
    """{(stage, target): {"mean", "lo", "hi", "n_seeds", "episodes"}} over the common length."""
    groups: dict[tuple[int, str], list[RunCurves]] = {}
    for r in runs:
        groups.setdefault((r.stage, r.target), []).append(r)
    out = {}
    for g, rs in sorted(groups.items()):
        n = min(r.episodes for r in rs)
        if episodes:
            n = min(n, episodes)
        if n == 0:
            continue
        m = np.stack([moving_average(r.series[key][:n], window) for r in rs])
        out[g] = {"mean": m.mean(0), "lo": m.min(0), "hi": m.max(0), "n_seeds": len(rs), "episodes": n,
                  "seeds": sorted(r.seed for r in rs)}
    return out


def plot_runs(
    runs: list[RunCurves], out: str | Path, metrics: tuple[str, ...] = ("reward", "success", "maxq"),
    window: int = 50, title: str | None = None, episodes: int | None = None,
) -> Path:
    """One PNG with a panel per metric; each (stage, target) group is a mean line + band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not runs:
        raise ValueError("plot: no runs given")
    for m in metrics:
        if m not in METRICS:
            raise ValueError(f"plot metric: {m!r} not in {sorted(METRICS)}")
    colors = {"double": "tab:blue", "dqn": "tab:red"}
    fig, axes = plt.subplots(len(metrics), 1, figsize=(9, 3.2 * len(metrics)), sharex=True, squeeze=False)
    for ax, m in zip(axes[:, 0], metrics):
        key, label = METRICS[m]
        for (stage, target), g in group_curves(runs, key, window, episodes).items():
            x = np.arange(1, g["episodes"] + 1)
            name = {"double": "Double DQN", "dqn": "DQN"}.get(target, target)
            c = colors.get(target)
            ax.plot(x, g["mean"], color=c, lw=1.5,
                    label=f"stage {stage} {name} (mean of {g['n_seeds']} seed{'s' if g['n_seeds'] != 1 else ''})")
            if g["n_seeds"] > 1:
                ax.fill_between(x, g["lo"], g["hi"], color=c, alpha=0.2, lw=0)
        ax.set_ylabel(label if window <= 1 else f"{label}\n(moving avg {window})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[-1, 0].set_xlabel("episode")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, out)


def summarize(runs: list[RunCurves], last: int = 200) -> list[dict]:
    """Per (stage, target): mean/std across seeds of the mean over the last ``last`` episodes."""
    rows = []
    groups: dict[tuple[int, str], list[RunCurves]] = {}
    for r in runs:
        groups.setdefault((r.stage, r.target), []).append(r)
    for (stage, target), rs in sorted(groups.items()):
        def stat(key: str, rs=rs) -> tuple[float, float]:
            v = np.array([r.series[key][-last:].mean() for r in rs if r.episodes])
            return float(v.mean()), float(v.std())
        rows.append({
            "stage": stage, "target": target, "seeds": sorted(r.seed for r in rs),
            "episodes": [r.episodes for r in rs],
            "reward_last": stat("total_reward"), "success_last": stat("success"),
            "maxq_last": stat("mean_max_q"),
            "reward_all": (float(np.mean([r.series["total_reward"].mean() for r in rs])),
                           float(np.std([r.series["total_reward"].mean() for r in rs]))),
            "reward_std_within": float(np.mean([r.series["total_reward"][-last:].std() for r in rs])),
        })
    return rows
