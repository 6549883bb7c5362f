"""The report's ablation of the learned fill: each piece over the default, on every set."""

from depthloop.evaluation.report import ablation_table, kinds_agreement


def _row(mae, interior=None):
    return {"hole_mae_px": mae} | ({"interior_hole_mae_px": interior} if interior else {})


def test_ablation_divides_each_piece_by_the_default_and_marks_what_a_set_lacks():
    evaluate = {"guided_gt": _row(0.5), "stereo_background": _row(1.0)}
    shifted = {"guided_gt": _row(3.0), "gated_gt": _row(1.0), "stereo_background": _row(2.0)}
    real = {
        "guided_gt": _row(6.0, 9.0),
        "stereo_background": _row(4.0, 6.0),
        "groups": {"a": {"guided_gt": _row(2.0), "stereo_background": _row(1.0)}},
    }
    lines = ablation_table(evaluate, shifted, real).splitlines()
    assert lines[0].split(" | ")[-2:] == ["real a", "real other holes |"]
    gt = next(line for line in lines if line.startswith("| guided_gt "))
    assert "0.50 (0.50x)" in gt and "3.00 (1.50x)" in gt and "6.00 (1.50x)" in gt
    assert "2.00 (2.00x)" in gt and gt.endswith("9.00 (1.50x) |")
    gated = next(line for line in lines if line.startswith("| gated_gt "))
    assert gated.split(" | ")[2] == "-" and "1.00 (0.50x)" in gated


def test_kinds_agreement_needs_every_set():
    full = {
        "protocol": {
            "kinds_spearman_hidden_vs_hole_mae": 0.9,
            "kinds_median_hidden_over_hole_mae": 0.5,
        }
    }
    line = kinds_agreement({"x": full, "y": full})
    assert "0.90 (x), 0.90 (y)" in line and "0.50x (y)" in line
    assert kinds_agreement({"x": full, "y": {}}) == ""
