"""The result of a sweep: its rows, the summary, and the folder it is saved to."""

from __future__ import annotations

import collections
import functools
import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import _jit, bounds
from .. import plots as plotting
from .._version import __version__
from ..descriptions._text import clip
from ..errors import InputError
from ..fileio import atomic_paths, json_text, open_input, write_npz
from ..models import compiled_tree
from ..models.base import FloatArray
from .config import PERCENTILES, SweepConfig

logger = logging.getLogger(__name__)


@dataclass
class SweepResult:
    """The rows of a sweep, with summaries, a table, plots and files.

    Attributes:
        config: The configuration that produced it.
        rows: One flat dict per finished Monte Carlo run, sorted by ``run``.
        nominal: The nominal run of each grid point (those that finished), sorted by ``point``.
        trajectories: Run number -> arrays, when trajectories were kept.
        wall_times: Run number -> time the run took in [s].
        elapsed: Wall-clock time of the whole sweep in [s].
        workers: Number of parallel workers used (Dask: the cluster's threads).
        backend: ``"serial"``, ``"threads"``, ``"processes"`` or ``"dask"``.
        interrupted: True if the sweep was stopped before every run finished.
    """

    config: SweepConfig
    rows: list[dict[str, Any]] = field(default_factory=list)
    nominal: list[dict[str, Any]] = field(default_factory=list)
    trajectories: dict[int, dict[str, FloatArray]] = field(default_factory=dict)
    wall_times: dict[int, float] = field(default_factory=dict)
    elapsed: float = 0.0
    workers: int = 1
    backend: str = "serial"
    interrupted: bool = False

    @property
    def runs(self) -> int:
        """Number of finished runs (Monte Carlo and nominal)."""
        return len(self.rows) + len(self.nominal)

    @property
    def throughput(self) -> float:
        """Finished simulations per second of wall-clock time."""
        return self.runs / self.elapsed if self.elapsed > 0 else math.nan

    def to_dataframe(self, *, nominal: bool = False) -> Any:
        """The rows as a :class:`pandas.DataFrame` (needs pandas).

        Args:
            nominal: Include the nominal runs (``sample == -1``).

        Raises:
            ImportError: If pandas is not installed (``pip install tsmc_pin[dask]``).
        """
        import pandas as pd

        rows = (self.nominal + self.rows) if nominal else self.rows
        return pd.DataFrame(rows).sort_values("run", ignore_index=True) if rows else pd.DataFrame()

    def summary(self) -> list[dict[str, Any]]:
        """Per grid point: run count, divergences, nominal, mean, percentiles and worst case.

        For ``iae`` and ``max_abs_e``: ``<metric>_nominal``, ``<metric>_mean``,
        ``<metric>_p50/p90/p95/p99`` (linear interpolation, as :func:`numpy.percentile`),
        ``<metric>_worst`` and ``<metric>_worst_sample``. Diverged runs count as infinite.
        """
        out = []
        nominal = {row["point"]: row for row in self.nominal}
        for point, gains in enumerate(self.config.points):
            rows = [row for row in self.rows if row["point"] == point]
            if not rows and point not in nominal:
                continue
            entry: dict[str, Any] = {"point": point, **gains, "runs": len(rows)}
            entry["diverged"] = sum(row["status"] != "ok" for row in rows)
            for metric in ("iae", "max_abs_e"):
                entry[f"{metric}_nominal"] = nominal[point][metric] if point in nominal else None
                values = np.array([row[metric] for row in rows], dtype=np.float64)
                if values.size:
                    finite = values[np.isfinite(values)]
                    entry[f"{metric}_mean"] = float(np.mean(finite)) if finite.size else math.inf
                    with np.errstate(invalid="ignore"):  # inf - inf between diverged runs
                        ranks = np.percentile(values, PERCENTILES)
                    ranks[np.isnan(ranks)] = math.inf
                    for p, value in zip(PERCENTILES, ranks):
                        entry[f"{metric}_p{p:g}"] = float(value)
                    worst = int(np.argmax(values))
                    entry[f"{metric}_worst"] = float(values[worst])
                    entry[f"{metric}_worst_sample"] = int(rows[worst]["sample"])
            out.append(entry)
        return out

    def report(self) -> dict[str, Any]:
        """Configuration, summary, timing and completeness, JSON-friendly."""
        return {
            "config": self.config.to_dict(),
            "summary": self.summary(),
            "runs": self.runs,
            "expected_runs": self.config.run_count,
            "interrupted": self.interrupted,
            "elapsed": self.elapsed,
            "workers": self.workers,
            "backend": self.backend,
            "throughput": self.throughput,
            "environment": _environment(),
        }

    # Figures (drawn by tsmc_pin.plots; files written atomically).

    def plot_histogram(self, path: str | Path, metric: str = "iae") -> Path:
        """Histogram of ``metric`` over the Monte Carlo runs, nominal and worst case marked
        (:func:`tsmc_pin.plotting.sweep_histogram`)."""
        return plotting.save_figure(plotting.sweep_histogram(self, metric), path)

    def plot_heatmap(self, path: str | Path, metric: str = "iae", stat: str = "worst") -> Path:
        """Heat map of ``<metric>_<stat>`` over a two-gain grid, a line over a one-gain grid
        (:func:`tsmc_pin.plotting.sweep_heatmap`).

        Raises:
            ParameterError: If the grid has no gain or more than two.
        """
        return plotting.save_figure(plotting.sweep_heatmap(self, metric, stat), path)

    # Files.

    def save(self, directory: str | Path, *, plots: bool = True) -> list[Path]:
        """Write ``runs.csv``, ``nominal.csv``, ``sweep.json`` (configuration and summary), if
        kept ``trajectories.npz``, and the plots into ``directory``.

        The folder holds one sweep. The data files are one unit
        (:func:`tsmc_pin.fileio.atomic_paths`): published together or not at all, and the files
        of :data:`FILES` that this sweep does not write (an older sweep's ``trajectories.npz``
        or figures) are removed with them.
        The figures are drawn afterwards from the saved sweep and published together: a figure
        that cannot be drawn never costs the data, and an old figure never stays beside new data.

        Returns:
            The files written.

        Raises:
            OutputError: If a file cannot be written.
        """

        folder = Path(directory).expanduser()
        report = json_text(self.report())
        writers: dict[str, Callable[[Path], object]] = {}
        for name, rows in (("runs.csv", self.rows), ("nominal.csv", self.nominal)):
            if rows:
                writers[name] = functools.partial(_write_csv, rows=rows)
        writers["sweep.json"] = lambda temp: temp.write_text(report, encoding="utf-8")
        if self.trajectories:
            arrays = {
                f"run{run}_{name}": value
                for run, arrays_ in sorted(self.trajectories.items())
                for name, value in arrays_.items()
            }
            writers["trajectories.npz"] = lambda temp: _write_npz(temp, arrays)
        written = [folder / name for name in writers]
        stale = [folder / name for name in FILES if name not in writers]
        with atomic_paths(written, remove=stale) as temps:
            for temp, write in zip(temps, writers.values()):
                write(temp)
        if plots and self.rows:
            figures: dict[str, Callable[[], Any]] = {
                "iae_histogram.png": lambda: plotting.sweep_histogram(self)
            }
            if 1 <= len(self.config.grid) <= 2:
                figures["gain_heatmap.png"] = lambda: plotting.sweep_heatmap(self)
            paths = [folder / name for name in figures]
            with atomic_paths(paths) as temps:
                for temp, draw_figure in zip(temps, figures.values()):
                    draw_figure().savefig(temp, format="png", dpi=plotting.SWEEP_DPI)
            written += paths
        return written


#: Every file :meth:`SweepResult.save` may write into its folder: the data, then the figures.
DATA_FILES = ("runs.csv", "nominal.csv", "sweep.json", "trajectories.npz")
FIGURE_FILES = ("iae_histogram.png", "gain_heatmap.png")
FILES = DATA_FILES + FIGURE_FILES


def _write_npz(path: Path, arrays: Mapping[str, Any]) -> None:
    with open(path, "wb") as stream:
        write_npz(stream, arrays)


def _environment() -> dict[str, Any]:
    """Versions that decide the numbers' last bits (see :mod:`tsmc_pin._jit`)."""
    import pinocchio

    numba_version = None
    if _jit.enabled():
        import numba

        numba_version = numba.__version__
    return {
        "tsmc_pin": __version__,
        "numpy": np.__version__,
        "pinocchio": pinocchio.__version__,
        "compiled_laws": numba_version is not None,
        # What dynamics="auto" runs on an arm of revolute and prismatic joints.
        "compiled_dynamics": compiled_tree.kernels() is not None,
        "numba": numba_version,
    }


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    import csv

    columns = list(dict.fromkeys(key for row in rows for key in row))
    with open(path, "w", encoding="utf-8", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})


def read_csv(path: str | Path) -> list[dict[str, Any]]:
    """Read a ``runs.csv`` written by :meth:`SweepResult.save` back into rows (exact floats).

    The file is opened by :func:`tsmc_pin.fileio.open_input`: a regular file of at most a tenth
    of the memory limit (its rows take about ten times its size in memory).

    Raises:
        InputError: If the file is missing, not a regular file, too large, not UTF-8 or not
            CSV, has a column name twice, or a row with more or fewer values than columns.
    """
    import csv
    import io as text_io

    source = Path(path).expanduser()
    limit = int(min(bounds.max_memory() / 10, 2**62))
    rows = []
    with open_input(source, what="CSV file", max_bytes=limit) as binary:
        stream = text_io.TextIOWrapper(binary, encoding="utf-8-sig", newline="")
        try:
            reader = csv.reader(stream, strict=True)
            header = next(reader, [])
            repeated = sorted(name for name, n in collections.Counter(header).items() if n > 1)
            if repeated:
                raise InputError(
                    source, f"not a CSV table of runs (the column {clip(repeated[0])!r} twice)"
                )
            for record in reader:
                if not record:  # a blank line (a hand-edited file's last one): no row
                    continue
                if len(record) != len(header):
                    raise InputError(
                        source,
                        f"not a CSV table of runs (line {reader.line_num}: {len(record)} "
                        f"values for {len(header)} columns)",
                    )
                rows.append({key: _parse(value) for key, value in zip(header, record)})
        except (csv.Error, UnicodeDecodeError) as err:
            raise InputError(source, f"not a CSV table of runs ({err})") from None
    return rows


def _parse(text: str) -> Any:
    if "_" in text:  # Python's int() and float() take 1_0 as 10; a CSV cell does not mean it
        return text
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text
