"""``results/learning_curves.png``: success on the square against training primitives and against robot time."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from . import store
from .cells import INFORMATION_LABELS, METHODS, Settings, seeds_text
from .curves import curve_points

#: printed under the figure, so that a reader of the image knows how to regenerate it
COMMAND = "python benchmarks/paper_table.py --report"
COLOURS = {"tsmpdqn": "C0", "mpdqn": "C1", "discrete": "C2", "continuous": "C3"}
STYLES = {"tsmpdqn_file_schedule": "--", "tsmpdqn_scaled": "-.", "continuous_unshaped_4x": ":"}


def write_figure(settings: Settings, curves: list[dict[str, str]]) -> Path | None:
    """Draw the H = 20 curves of every method in ``curves`` (a placeholder text without any) and write the PNG: one
    row of panels per information setting (the env's reward, with shaping), against training primitives (up to the
    table's budget) and against robot time (all of it, a continued run included)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(INFORMATION_LABELS), 2, figsize=(13, 4.2 * len(INFORMATION_LABELS)), sharey=True,
                             squeeze=False)
    budget_x = 0.0
    for row, (information, label) in zip(axes, INFORMATION_LABELS.items(), strict=True):
        ax, ax_time = row
        plotted = False
        for spec in METHODS.values():
            if spec.information != information:
                continue
            points = curve_points(curves, spec.name)
            if not points:
                continue
            means = 100 * np.array([p["mean"] for p in points])
            stds = 100 * np.array([p["std"] for p in points])
            low, high = np.clip(means - stds, 0, 100), np.clip(means + stds, 0, 100)
            n = int(max(p["seeds"] for p in points))
            # a family keeps its colour in both settings; variants of a setting differ by line style
            style = STYLES.get(spec.name, "-")
            xs = [p["x"] for p in points]
            if not spec.continues:
                budget_x = max(budget_x, xs[-1])
            line, = ax.plot(xs, means, style, color=COLOURS[spec.timing_key], label=f"{spec.label} ({seeds_text(n)})")
            ax.fill_between(xs, low, high, color=line.get_color(), alpha=0.2)
            hours = [p["robot_time"] / 3600 for p in points]
            ax_time.plot(hours, means, style, color=line.get_color())
            ax_time.fill_between(hours, low, high, color=line.get_color(), alpha=0.2)
            plotted = True
        ax.set_xlabel("training primitives (Continuous: primitives of equal robot time)")
        ax.set_ylabel("deterministic success on the square (%)")
        ax.set_ylim(-2, 102)
        ax.set_title(f"H = 20, {label}")
        ax_time.set_xlabel("simulated robot time trained (h, mean over seeds)")
        ax_time.set_title(f"{label.capitalize()}, against the robot time each method spent")
        ax_time.grid(alpha=0.3)
        ax.grid(alpha=0.3)
        if plotted:
            ax.legend(loc="lower right", fontsize=8)
        else:
            ax.text(0.5, 0.5, "no runs yet", ha="center", va="center", transform=ax.transAxes)
    if budget_x > 0:
        for ax in axes[:, 0]:
            ax.set_xlim(-0.02 * budget_x, 1.02 * budget_x)
    fig.tight_layout()
    fig.text(0.5, -0.01, f"regenerate: {COMMAND}", ha="center", va="top", fontsize=8, color="0.4")
    path = settings.results_dir / "learning_curves.png"
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    store.atomic_write_bytes(path, buffer.getvalue())
    return path
