"""The learning curve as a PNG: 24 s forward displacement / Hildebrand's, and validation success, against
training wall time."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path


def plot_curve(
    rows: list[dict[str, float]],
    path: Path,
    *,
    title: str,
    goal_ratio: float = 1.3,
    marks: Sequence[tuple[float, str]] = (),
) -> None:
    """``marks``: (wall time in s, label) of vertical lines, e.g. where a fine-tune stage starts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    minutes = [r["wall_s"] / 60.0 for r in rows]
    ax.plot(minutes, [r["ratio"] for r in rows], marker="o", label="24 s displacement / Hildebrand")
    ax.axhline(goal_ratio, color="tab:red", linestyle="--", label=f"{goal_ratio:g}× goal")
    ax.axhline(1.0, color="grey", linewidth=0.8)
    for wall_s, label in marks:
        ax.axvline(wall_s / 60.0, color="tab:purple", linestyle=":", linewidth=1.2)
        ax.annotate(
            label,
            (wall_s / 60.0, 0.55),
            xycoords=("data", "axes fraction"),
            xytext=(-4, 0),
            textcoords="offset points",
            ha="right",
            fontsize=7,
            color="tab:purple",
        )
    for r, m in zip(rows, minutes, strict=True):
        ax.annotate(
            f"{int(r['steps'] / 1000)}k", (m, r["ratio"]), textcoords="offset points", xytext=(0, 6), fontsize=7
        )
    ax.set_xlabel("training wall time (min, this machine)")
    ax.set_ylabel("forward displacement ratio")
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    if rows and "success" in rows[0]:
        right = ax.twinx()
        right.plot(minutes, [100 * r["success"] for r in rows], marker="s", color="tab:green", alpha=0.7)
        right.set_ylabel("validation success (%)", color="tab:green")
        right.set_ylim(-5, 105)
        handles += right.get_lines()
        labels += ["validation success (goal, DY ≤ 0.05 m)"]
    ax.legend(handles, labels, loc="lower right", fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
