"""The paper's Figure 11 as a PNG: accuracy and loss per epoch, one colour per loop iteration.

Drawn from the ``train@k`` logs (``epoch``, ``train_loss``, ``val_loss``, ``train_accuracy``,
``val_accuracy``; tab-separated) with matplotlib's Agg canvas and its default style, without
pyplot's global state; the PNG carries no metadata, so the same logs give the same bytes.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.style
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from depthloop.errors import file_error
from depthloop.io.atomic import atomic_file

LOG_COLUMNS = ("epoch", "train_loss", "val_loss", "train_accuracy", "val_accuracy")
FIGURE_SIZE_IN = (11.0, 4.2)  # two panels side by side, readable on a README page
DPI = 100
# No "Software" text chunk (matplotlib's version): the bytes depend on the curves only.
PNG_METADATA = {"Software": None}


def read_training_log(path: str | Path) -> pd.DataFrame:
    """One ``train@k`` log as a table with the columns of ``LOG_COLUMNS``."""
    path = Path(path)
    if not path.is_file():
        raise file_error(path, "training log missing; run its train stage first")
    log = pd.read_csv(path, sep="\t")
    missing = [column for column in LOG_COLUMNS if column not in log.columns]
    if missing or log.empty:
        raise file_error(
            path,
            f"expected a training log with columns {list(LOG_COLUMNS)} and one row per epoch, "
            f"found columns {list(log.columns)} and {len(log)} rows; re-run its train stage",
        )
    return log


def draw_training_curves(logs: dict[int, pd.DataFrame]) -> Figure:
    """Figure 11: (a) accuracy (Eq. 3), (b) MSE loss per epoch; k -> that iteration's log.

    Validation is the solid line, training the dashed one, in the iteration's colour.
    """
    with matplotlib.style.context("default"):  # ignore any matplotlibrc of the user
        figure = Figure(figsize=FIGURE_SIZE_IN, dpi=DPI, layout="constrained")
        FigureCanvasAgg(figure)
        accuracy, loss = figure.subplots(1, 2)
        for index, (k, log) in enumerate(sorted(logs.items())):
            colour = f"C{index % 10}"
            accuracy.plot(log["epoch"], log["val_accuracy"], color=colour, label=f"k = {k}")
            accuracy.plot(log["epoch"], log["train_accuracy"], color=colour, linestyle="--")
            loss.plot(log["epoch"], log["val_loss"], color=colour, label=f"k = {k}")
            loss.plot(log["epoch"], log["train_loss"], color=colour, linestyle="--")
        accuracy.set(title="(a) accuracy (Eq. 3) per epoch", xlabel="epoch", ylabel="accuracy (%)")
        loss.set(title="(b) loss per epoch", xlabel="epoch", ylabel="MSE loss", yscale="log")
        for axes in (accuracy, loss):
            axes.grid(alpha=0.3)
            axes.xaxis.get_major_locator().set_params(integer=True)
        accuracy.legend(title="iteration (solid: val, dashed: train)", fontsize="small")
        figure.suptitle("Figure 11: training curves of the loop's U-Nets")
    return figure


def write_training_figure(log_paths: dict[int, Path], out: str | Path) -> None:
    """Read the logs of iterations k -> path and write Figure 11 to ``out`` (PNG, atomically)."""
    figure = draw_training_curves({k: read_training_log(path) for k, path in log_paths.items()})
    with matplotlib.style.context("default"), atomic_file(out) as tmp:
        figure.savefig(tmp, format="png", metadata=PNG_METADATA)
