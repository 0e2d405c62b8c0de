"""The thesis's stated extents against the sampler's (the rig fit of docs/thesis.md §1)."""

import pytest

from stereo_lightning.studio.thesis_extents import (
    THESIS_SETS,
    Extents,
    relative_errors,
    scan,
    score,
)
from tests.helpers import REPO


def test_errors_compare_the_larger_extent_and_the_centre_with_the_stated_half_width():
    stated = next(s for s in THESIS_SETS if s.key == "sequences-12-20")  # ±4, ±2.5, 12–20
    found = Extents(10, (14.0, 18.0), (-3.0, 5.0), (-2.0, 3.0), 1.0, 1.0)
    errors = relative_errors(stated, found)
    assert errors["y"] == pytest.approx(5.0 / 4.0 - 1)
    assert errors["z"] == pytest.approx(3.0 / 2.5 - 1)
    assert errors["z_asymmetry"] == pytest.approx(0.5 / 2.5)
    assert errors["x_span"] == pytest.approx(4.0 / 8.0 - 1)


def test_the_fitted_field_explains_the_pairs_y_and_the_first_guess_does_not():
    rows = scan([70.0, 90.0], REPO / "configs" / "render", pairs=600, sequences=300)
    pairs = {r["hfov_deg"]: r["errors"]["y"] for r in rows if r["set"] == "pairs-12-20"}
    assert abs(pairs[70.0]) < 0.15 < pairs[90.0]
    assert score(rows, 70.0) < score(rows, 90.0)
    sphere = next(r for r in rows if r["set"] == "sphere-grid" and r["hfov_deg"] == 70.0)
    assert sphere["extents"]["count"] > 229  # a 4 m sphere at 70°: a larger grid than 229
