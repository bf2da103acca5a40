"""Learning curves over seeds, as the report's table and the figure read them from ``learning_curves.csv``."""

from __future__ import annotations

import numpy as np

from .cells import TRANSFER_HORIZON


def curve_points(curves: list[dict[str, str]], method: str, horizon: int = TRANSFER_HORIZON) -> list[dict[str, float]]:
    """One method's learning curve over its seeds: per point of the primitive(-equivalent) grid, the mean and std
    of success (0-1), the mean robot time trained so far (s) and the number of seeds, in grid order.

    Robot time differs between seeds at the same grid point (primitives take as long as they run), so it is
    averaged: what a robot would have spent on the way to that point.
    """
    by_x: dict[int, list[tuple[float, float]]] = {}
    for r in curves:
        if r["method"] == method and r["horizon"] == str(horizon):
            # continuous points fall on the same primitive-equivalent grid for every seed; round away float noise
            by_x.setdefault(round(float(r["primitive_equivalent"])), []).append(
                (float(r["success_rate"]), float(r["robot_time"])))
    points = []
    for x in sorted(by_x):
        success = np.array([v[0] for v in by_x[x]])
        points.append({"x": float(x), "mean": float(success.mean()), "std": float(success.std()),
                       "robot_time": float(np.mean([v[1] for v in by_x[x]])), "seeds": float(len(success))})
    return points


def robot_time_to(points: list[dict[str, float]], threshold: float) -> dict[str, float] | None:
    """The first curve point whose mean success over seeds reaches ``threshold`` (0-1), or None."""
    return next((p for p in points if p["mean"] >= threshold - 1e-9), None)
