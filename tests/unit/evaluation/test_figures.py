"""Figure 11 as a PNG: one curve per iteration and split, the logged values, the same bytes."""

from __future__ import annotations

import numpy as np
import pytest

from depthloop.errors import DepthloopError
from depthloop.evaluation.figures import (
    draw_training_curves,
    read_training_log,
    write_training_figure,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
HEADER = "epoch\ttrain_loss\tval_loss\ttrain_accuracy\tval_accuracy\n"


@pytest.fixture
def logs(tmp_path):
    """Iterations 1 and 2, three epochs each, with distinct values."""
    paths = {}
    for k in (1, 2):
        rows = [
            f"{epoch}\t{0.03 / (epoch * k)}\t{0.02 / (epoch * k)}\t{10.0 * epoch + k}\t"
            f"{12.0 * epoch + k}\n"
            for epoch in (1, 2, 3)
        ]
        paths[k] = tmp_path / f"iter_{k}.tsv"
        paths[k].write_text(HEADER + "".join(rows))
    return paths


def test_curves_are_the_logged_values(logs):
    figure = draw_training_curves({k: read_training_log(path) for k, path in logs.items()})
    accuracy, loss = figure.axes
    assert len(accuracy.lines) == len(loss.lines) == 4  # val and train of each iteration
    val_accuracy_2 = accuracy.lines[2]  # iteration 2, solid
    np.testing.assert_array_equal(val_accuracy_2.get_xdata(), [1, 2, 3])
    np.testing.assert_allclose(val_accuracy_2.get_ydata(), [14.0, 26.0, 38.0])
    assert val_accuracy_2.get_linestyle() == "-" and accuracy.lines[3].get_linestyle() == "--"
    np.testing.assert_allclose(loss.lines[1].get_ydata(), [0.03, 0.015, 0.01])
    assert [t.get_text() for t in accuracy.get_legend().get_texts()] == ["k = 1", "k = 2"]
    assert loss.get_yscale() == "log"


def test_png_bytes_depend_only_on_the_logs(logs, tmp_path):
    first, second = tmp_path / "a" / "figure11.png", tmp_path / "b" / "figure11.png"
    write_training_figure(logs, first)
    write_training_figure(logs, second)
    data = first.read_bytes()
    assert data.startswith(PNG_SIGNATURE)
    assert data == second.read_bytes()
    assert b"tEXt" not in data and b"matplotlib" not in data  # no version or date stamp
    logs[2].write_text(logs[2].read_text().replace("38.0", "39.0"))
    write_training_figure(logs, second)
    assert second.read_bytes() != data


def test_missing_or_wrong_log_names_the_file(logs, tmp_path):
    with pytest.raises(DepthloopError, match="iter_9.tsv: training log missing"):
        write_training_figure({9: tmp_path / "iter_9.tsv"}, tmp_path / "out.png")
    logs[1].write_text("epoch\tloss\n1\t0.5\n")
    with pytest.raises(DepthloopError, match="iter_1.tsv: expected a training log with columns"):
        write_training_figure(logs, tmp_path / "out.png")
    assert not (tmp_path / "out.png").exists()
