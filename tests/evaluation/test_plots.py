"""The residual figure every model's report draws: error against true value, per axis."""

import numpy as np
import pytest

from stereo_lightning.evaluation.plots import residual_figure, save_figure

TRUE = np.array([[12.0, 0.0, 0.0], [20.0, 1.0, -1.0], [30.0, -1.0, 2.0]])


@pytest.mark.parametrize("against_range, panels", [(False, 3), (True, 6)])
def test_one_panel_per_axis_and_a_row_against_range_on_request(against_range, panels):
    figure = residual_figure(
        TRUE + np.array([0.03, 0.04, 0.0]), TRUE, "net", against_range=against_range
    )
    axes = figure.get_axes()
    assert len(axes) == panels
    # Titles in the axes' unit, metres.
    assert [a.get_title() for a in axes[:3]] == [
        "x: RMSE 0.030 m",
        "y: RMSE 0.040 m",
        "z: RMSE 0.000 m",
    ]
    assert [a.get_xlabel() for a in axes[:3]] == ["true x (m)", "true y (m)", "true z (m)"]
    if against_range:
        assert {a.get_xlabel() for a in axes[3:]} == {"range: true x (m)"}
        # Row 2 does not repeat x against true x: the Euclidean error (0.05 m) comes first…
        first = axes[3].collections[0].get_offsets()
        np.testing.assert_allclose(first, np.column_stack([TRUE[:, 0], [0.05] * 3]))
        assert axes[3].get_title() == "all axes: RMSE 0.050 m"
        # …then the y errors (0.04 m) against the true x.
        offsets = axes[4].collections[0].get_offsets()
        np.testing.assert_allclose(offsets, np.column_stack([TRUE[:, 0], [0.04] * 3]))
    assert figure.texts[0].get_text() == "net"


def test_save_figure_writes_the_png_and_leaves_no_temporary(tmp_path):
    path = save_figure(residual_figure(TRUE, TRUE), tmp_path / "sub" / "residuals.png")
    assert path.stat().st_size > 1000
    assert [p.name for p in path.parent.iterdir()] == ["residuals.png"]
