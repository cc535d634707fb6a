"""The harness's outputs: per-seed aggregation (mean ± std over seeds), Markdown, CSV and PNG plots."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from salamander_rt.eval.harness import EpisodeResult
from salamander_rt.eval.metrics import SUCCESS_DY_M, SUCCESS_MDB_M

FIGURES = ("mdb_m", "dy_m", "atb_ticks", "success_rate", "displacement_24s_m")


@dataclass(frozen=True)
class MethodSummary:
    """A method's figures: ``per_seed[figure]`` is one value per seed (ATB: NaN if no episode of the
    seed reached the goal)."""

    method: str
    episodes: int
    per_seed: dict[str, list[float]]

    def mean(self, figure: str) -> float:
        values = np.array(self.per_seed[figure], dtype=np.float64)
        return float(np.nanmean(values)) if np.isfinite(values).any() else float("nan")

    def std(self, figure: str) -> float:
        values = np.array(self.per_seed[figure], dtype=np.float64)
        return float(np.nanstd(values)) if np.isfinite(values).any() else float("nan")


def summarise(results: Sequence[EpisodeResult]) -> list[MethodSummary]:
    summaries = []
    for method in dict.fromkeys(r.method for r in results):
        mine = [r for r in results if r.method == method]
        per_seed: dict[str, list[float]] = {f: [] for f in FIGURES}
        for seed in sorted({r.seed for r in mine}):
            rs = [r for r in mine if r.seed == seed]
            reached = [r.ticks_to_goal for r in rs if r.ticks_to_goal is not None and r.success]
            per_seed["mdb_m"].append(float(np.mean([r.mdb_m for r in rs])))
            per_seed["dy_m"].append(float(np.mean([r.dy_m for r in rs])))
            per_seed["atb_ticks"].append(float(np.mean(reached)) if reached else float("nan"))
            per_seed["success_rate"].append(float(np.mean([r.success for r in rs])))
            per_seed["displacement_24s_m"].append(float(np.mean([r.displacement_24s_m for r in rs])))
        summaries.append(MethodSummary(method, len(mine), per_seed))
    return summaries


def _cell(summary: MethodSummary, figure: str, digits: int) -> str:
    mean, std = summary.mean(figure), summary.std(figure)
    if not np.isfinite(mean):
        return "—"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def markdown_table(summaries: Sequence[MethodSummary], baseline: str | None = "hildebrand") -> str:
    base = next((s for s in summaries if s.method == baseline), None)
    lines = [
        "| method | MDB (m) | DY (m) | ATB (ticks) | success | 24 s forward (m) | × Hildebrand |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in summaries:
        ratio = s.mean("displacement_24s_m") / base.mean("displacement_24s_m") if base else float("nan")
        lines.append(
            f"| {s.method} | {_cell(s, 'mdb_m', 3)} | {_cell(s, 'dy_m', 3)} | {_cell(s, 'atb_ticks', 0)} | "
            f"{100 * s.mean('success_rate'):.1f} % | {_cell(s, 'displacement_24s_m', 3)} | "
            f"{'—' if not np.isfinite(ratio) else f'{ratio:.2f}'} |"
        )
    return "\n".join(lines)


def write_outputs(results: Sequence[EpisodeResult], out: Path, *, title: str, command: str) -> list[MethodSummary]:
    out.mkdir(parents=True, exist_ok=True)
    summaries = summarise(results)
    seeds = len(summaries[0].per_seed["mdb_m"]) if summaries else 0
    per_seed = summaries[0].episodes // max(1, seeds) if summaries else 0
    text = (
        f"# {title}\n\n`{command}`\n\n{seeds} seeds × {per_seed} episodes per method; "
        f"mean ± std over seeds. Success: MDB ≤ {SUCCESS_MDB_M} m and DY ≤ {SUCCESS_DY_M} m. "
        "ATB: control ticks (100 Hz) to the goal, successful episodes only.\n\n"
        f"{markdown_table(summaries)}\n"
    )
    (out / "results.md").write_text(text)
    with (out / "results.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method", "figure", "mean", "std", *[f"seed{i}" for i in range(seeds)]])
        for s in summaries:
            for figure in FIGURES:
                writer.writerow([s.method, figure, s.mean(figure), s.std(figure), *s.per_seed[figure]])
    with (out / "episodes.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            ["method", "seed", "episode", "mdb_m", "dy_m", "ticks_to_goal", "success", "displacement_24s_m", "fell"]
        )
        for r in results:
            writer.writerow(
                [r.method, r.seed, r.episode, r.mdb_m, r.dy_m, r.ticks_to_goal, r.success, r.displacement_24s_m, r.fell]
            )
    plot_results(results, out)
    return summaries


def plot_results(results: Sequence[EpisodeResult], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(dict.fromkeys(r.method for r in results))
    colours = dict(zip(methods, plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False))
    fig, ax = plt.subplots(figsize=(7, 4))
    for method in methods:
        runs = [r for r in results if r.method == method]
        grid = np.arange(0.0, 24.0 + 1e-9, 0.1)
        curves = np.array([np.interp(grid, r.times_s, r.xy_m[:, 0] - r.xy_m[0, 0], right=np.nan) for r in runs])
        mean, std = np.nanmean(curves, axis=0), np.nanstd(curves, axis=0)
        ax.plot(grid, mean, color=colours[method], label=method)
        ax.fill_between(grid, mean - std, mean + std, color=colours[method], alpha=0.2)
    ax.set_xlabel("walking time (s)")
    ax.set_ylabel("forward displacement (m)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "displacement.png", dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 3.6))
    for method in methods:
        for i, r in enumerate(r for r in results if r.method == method):
            ax.plot(
                r.xy_m[:, 0],
                r.xy_m[:, 1],
                color=colours[method],
                alpha=0.35,
                linewidth=0.8,
                label=method if i == 0 else None,
            )
    from matplotlib.patches import Circle

    ax.add_patch(Circle((2.0, 0.0), SUCCESS_MDB_M, color="tab:red", alpha=0.15, label="goal (0.15 m)"))
    ax.plot([2.0], [0.0], "o", color="tab:red", markersize=8, label="target")
    ax.axhspan(-SUCCESS_DY_M, SUCCESS_DY_M, color="grey", alpha=0.1, label="|y| ≤ 0.05 m")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "trajectories.png", dpi=120)
    plt.close(fig)
