"""The learning curve as a PNG: 24 s forward displacement / Hildebrand's, against wall time."""

from __future__ import annotations

from pathlib import Path


def plot_curve(rows: list[dict[str, float]], path: Path, *, title: str, goal_ratio: float = 1.3) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    minutes = [r["wall_s"] / 60.0 for r in rows]
    ax.plot(minutes, [r["ratio"] for r in rows], marker="o", label="policy / Hildebrand (24 s displacement)")
    if rows and "success" in rows[0]:
        ax.plot(
            minutes,
            [r["success"] * 2.5 for r in rows],
            marker="s",
            color="tab:green",
            alpha=0.6,
            label="validation success (× 2.5: 1.0 = 40 %, 2.5 = 100 %)",
        )
    ax.axhline(goal_ratio, color="tab:red", linestyle="--", label=f"{goal_ratio:g}× goal")
    ax.axhline(1.0, color="grey", linewidth=0.8)
    ax.set_xlabel("training wall time (min, this machine)")
    ax.set_ylabel("forward displacement ratio")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    top = ax.secondary_xaxis("top", functions=(lambda m: m, lambda m: m))
    top.set_xlabel("")
    for r, m in zip(rows, minutes, strict=True):
        ax.annotate(
            f"{int(r['steps'] / 1000)}k",
            (m, r["ratio"]),
            textcoords="offset points",
            xytext=(0, 6),
            fontsize=7,
            ha="center",
        )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
