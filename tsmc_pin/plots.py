"""Figures of a :class:`~tsmc_pin.Result` in the style of the paper's Appendix I, as PNG.

Four figures: joint angles against the reference, the tracking error, the torque, and the
sliding variable (when the controller has one); for a task-space reference two more, the
tool's position against the desired one and its position and orientation errors. Each has
one panel per joint (up to :data:`MAX_PANELS`; more joints share one panel). matplotlib is
imported here only, with the Agg backend through :class:`matplotlib.figure.Figure` (no
pyplot, no global state). The figures of a run are one unit (:func:`tsmc_pin.fileio.atomic_paths`):
all are published together, or none, and a figure of an older run that this one does not have
(``sliding.png``) is removed with them. Joint names are drawn as plain text, never as
matplotlib math.
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from .errors import ParameterError
from .fileio import atomic_paths
from .fileio import save_figure as save
from .models.base import FloatArray
from .result import Result

logger = logging.getLogger(__name__)

#: Largest number of joints that get a panel each.
MAX_PANELS = 6
#: The figures :func:`plot_result` writes, by file stem.
FIGURES = ("tracking", "error", "torque", "sliding", "tool", "tool_error")
#: Figures whose initial transient may dwarf the rest (s(0) = -24.2 and 4.4 kN m on the paper
#: run): their axes are fitted to the run after its first :data:`TRANSIENT_SHARE` when the
#: transient is :data:`OFF_SCALE_FACTOR` times larger, and the peak is written on the panel.
ZOOMED = ("torque", "sliding")
TRANSIENT_SHARE = 0.05
OFF_SCALE_FACTOR = 5.0


def plot_result(
    result: Result,
    directory: str | Path,
    *,
    prefix: str = "",
    title: str | None = None,
    dpi: int = 120,
) -> list[Path]:
    """Write the Appendix-style figures of ``result`` into ``directory``.

    Args:
        result: The run to plot (plots never re-simulate).
        directory: Folder for the PNG files (created if missing).
        prefix: Prefix of the file names (``"<prefix>tracking.png"``, ...).
        title: Title above each figure (default: the controller's name).
        dpi: Resolution in dots per inch.

    Returns:
        The paths written, in the order of :data:`FIGURES` (no sliding figure without ``s``;
        the tool's position and error, in [mm] and [mrad], for a task-space reference only).

    Raises:
        OutputError: If a file cannot be written.
    """

    folder = Path(directory).expanduser()
    name = title or str(result.metadata.get("controller", {}).get("name", "run"))
    t = result.t
    specs: list[tuple[str, str, Sequence[tuple[FloatArray, str, dict[str, Any]]]]] = [
        (
            "tracking",
            "joint position [rad]",
            [
                (result.x, "q", {"color": "tab:blue"}),
                (result.x_ref, "q_d", {"color": "tab:red", "linestyle": "--"}),
            ],
        ),
        ("error", "tracking error e = q - q_d [rad]", [(result.e, "e", {"color": "tab:blue"})]),
        ("torque", "joint torque τ [N m]", [(result.tau, "τ", {"color": "tab:green"})]),
    ]
    if result.s is not None:
        specs.append(("sliding", "sliding variable s", [(result.s, "s", {"color": "tab:purple"})]))
    panels: dict[str, Sequence[str]] = {}
    if result.tool is not None and result.tool_ref is not None and result.tool_error is not None:
        frame = result.task_frame
        specs.append(
            (
                "tool",
                f"position of {frame} [m]",
                [
                    (result.tool, "p", {"color": "tab:blue"}),
                    (result.tool_ref, "p_d", {"color": "tab:red", "linestyle": "--"}),
                ],
            )
        )
        panels["tool"] = ("x", "y", "z")
        error = result.tool_error * 1e3
        names: Sequence[str] = ["position [mm]", "orientation [mrad]"]
        if not np.any(np.isfinite(error[:, 1])):  # the orientation is free
            error, names = error[:, :1], names[:1]
        specs.append(("tool_error", f"error of {frame}", [(error, "error", {"color": "tab:blue"})]))
        panels["tool_error"] = names
    written = [folder / f"{prefix}{stem}.png" for stem, _, _ in specs]
    stale = [path for path in figure_paths(folder, prefix) if path not in written]
    missing: set[str] = set()
    with atomic_paths(written, remove=stale) as temps:
        for temp, (stem, ylabel, series) in zip(temps, specs):
            heading = f"{name}: {stem}"
            names = panels.get(stem, result.joint_names)
            missing |= _figure(temp, t, series, names, ylabel, heading, dpi, stem in ZOOMED)
    if missing:
        logger.warning(
            "%d characters of the joint names or the title have no glyph in the font and are "
            "drawn as boxes in the figures",
            len(missing),
        )
    logger.info("wrote %d figures to %s", len(written), folder)
    return written


def figure_paths(directory: str | Path, prefix: str = "") -> list[Path]:
    """Every file :func:`plot_result` may write into ``directory``, in :data:`FIGURES` order."""
    folder = Path(directory).expanduser()
    return [folder / f"{prefix}{stem}.png" for stem in FIGURES]


def _figure(
    path: Path,
    t: FloatArray,
    series: Sequence[tuple[FloatArray, str, dict[str, Any]]],
    joint_names: Sequence[str],
    ylabel: str,
    title: str,
    dpi: int,
    zoom: bool = False,
) -> set[str]:
    """Draw and save one figure; returns matplotlib's messages about missing glyphs."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    nv = len(joint_names)
    panels = nv if nv <= MAX_PANELS else 1
    fig = Figure(figsize=(8.0, 1.9 * panels + 0.8), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(panels, 1, sharex=True, squeeze=False)[:, 0]
    for j, joint in enumerate(joint_names):
        ax = axes[j] if panels > 1 else axes[0]
        for values, label, style in series:
            text = f"{label} ({joint})" if panels == 1 else label
            ax.plot(t, values[:, j], linewidth=1.0, label=text, **(style if panels > 1 else {}))
        if panels > 1:
            ax.set_ylabel(joint, parse_math=False)
            ax.grid(True, alpha=0.3)
            if zoom:
                _fit_after_transient(ax, t, series[0][0][:, j])
    if panels == 1:
        axes[0].set_ylabel(ylabel)
        axes[0].grid(True, alpha=0.3)
        legend = axes[0].legend(fontsize="small", ncol=2)
    else:
        legend = axes[0].legend(fontsize="small", loc="upper right")
        fig.supylabel(ylabel)
    for text in legend.get_texts():
        text.set_parse_math(False)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title, parse_math=False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fig.savefig(path, format="png", dpi=dpi)
    return _missing_glyphs(caught)


def _missing_glyphs(caught: Sequence[warnings.WarningMessage]) -> set[str]:
    """matplotlib's per-glyph warnings, to be logged once; any other warning is logged."""
    glyphs = {str(w.message) for w in caught if "missing from" in str(w.message)}
    for w in caught:
        if "missing from" not in str(w.message):
            logger.warning("%s: %s", w.category.__name__, " ".join(str(w.message).split()))
    return glyphs


def _fit_after_transient(ax: Any, t: FloatArray, values: FloatArray) -> None:
    """Fit the y axis to the run after its initial transient, if the transient dwarfs it."""
    start = int(len(values) * TRANSIENT_SHARE)
    rest = values[start:]
    if rest.size < 2 or not np.all(np.isfinite(values)):
        return
    low, high = float(rest.min()), float(rest.max())
    span = max(high - low, 1e-12 * max(1.0, abs(high)))
    if float(values.max() - values.min()) <= OFF_SCALE_FACTOR * span:
        return
    margin = 0.15 * span
    ax.set_ylim(low - margin, high + margin)
    peak = int(np.argmax(np.abs(values)))
    ax.annotate(
        f"off scale: {values[peak]:.4g} at t = {t[peak]:.3g} s",
        xy=(0.01, 0.95),
        xycoords="axes fraction",
        va="top",
        fontsize="small",
        color="0.35",
    )


# Sweeps.

#: Resolution of the sweep figures, in dots per inch.
SWEEP_DPI = 120


def _sweep_figure() -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.4), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


class SweepData(Protocol):
    """What the sweep figures read of a :class:`~tsmc_pin.sweep.SweepResult` (so that this
    module, below :mod:`tsmc_pin.sweep`, does not import it)."""

    rows: list[dict[str, Any]]
    nominal: list[dict[str, Any]]
    config: Any  # its name, grid and points

    def summary(self) -> list[dict[str, Any]]: ...


def sweep_histogram(result: SweepData, metric: str = "iae") -> Any:
    """The histogram of ``metric`` over a sweep's Monte Carlo runs, the nominal plant and the
    worst case marked (a matplotlib Figure)."""
    fig = _sweep_figure()
    ax = fig.add_subplot(1, 1, 1)
    values = np.array([row[metric] for row in result.rows], dtype=np.float64)
    finite = values[np.isfinite(values)]
    if finite.size:
        ax.hist(finite, bins=min(50, max(10, finite.size // 20)), color="#3572b0", alpha=0.85)
        ax.axvline(float(np.max(finite)), color="#c0392b", ls="--", label="worst case")
    for row in result.nominal[:1]:
        ax.axvline(row[metric], color="#222222", label="nominal plant")
    diverged = int(values.size - finite.size)
    unit = "rad s" if metric.startswith("iae") else "rad"
    what = {"iae": "IAE summed over the joints", "max_abs_e": "largest |e| over the run"}
    ax.set_xlabel(f"{what.get(metric, metric)} [{unit}]")
    ax.set_ylabel("runs")
    title = f"{result.config.name}: {values.size} runs"
    ax.set_title(title + (f", {diverged} diverged" if diverged else ""), parse_math=False)
    if finite.size or result.nominal:
        ax.legend()
    return fig


def sweep_heatmap(result: SweepData, metric: str = "iae", stat: str = "worst") -> Any:
    """``<metric>_<stat>`` over a sweep's gain grid: a heat map over two gains, a line over one.

    Raises:
        ParameterError: If the grid has no gain or more than two.
    """
    keys = list(result.config.grid)
    if not 1 <= len(keys) <= 2:
        raise ParameterError("grid", keys, "one or two gains for a heat map")
    summary = {entry["point"]: entry for entry in result.summary()}
    column = f"{metric}_{stat}"
    fig = _sweep_figure()
    ax = fig.add_subplot(1, 1, 1)
    points = result.config.points
    values = np.array(
        [summary.get(i, {}).get(column, math.nan) or math.nan for i in range(len(points))],
        dtype=np.float64,
    )
    if len(keys) == 1:
        ax.plot(result.config.grid[keys[0]], values, "o-")
        ax.set_xlabel(keys[0])
        ax.set_ylabel(column)
    else:
        xs, ys = result.config.grid[keys[1]], result.config.grid[keys[0]]
        grid = values.reshape(len(ys), len(xs))
        image = ax.imshow(
            np.where(np.isfinite(grid), grid, np.nan),
            origin="lower",
            aspect="auto",
            cmap="viridis",
        )
        ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
        ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys])
        ax.set_xlabel(keys[1])
        ax.set_ylabel(keys[0])
        finite = grid[np.isfinite(grid)]
        middle = (finite.min() + finite.max()) / 2 if finite.size else 0.0
        for (i, j), value in np.ndenumerate(grid):
            text = f"{value:.3g}" if np.isfinite(value) else "div."
            color = "k" if np.isfinite(value) and value > middle else "w"  # viridis: light
            ax.text(j, i, text, ha="center", va="center", color=color, fontsize=8)
        fig.colorbar(image, ax=ax, label=column)
    ax.set_title(
        f"{result.config.name}: {column} over {result.config.samples} samples", parse_math=False
    )
    return fig


def save_figure(fig: Any, path: str | Path) -> Path:
    """Write a figure as PNG (atomically: :func:`tsmc_pin.fileio.save_figure`)."""

    return save(fig, Path(path).expanduser(), dpi=SWEEP_DPI)
