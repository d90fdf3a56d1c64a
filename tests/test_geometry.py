import numpy as np
import pytest

from fitrl.envs.config import SimConfig, check_fit_amount
from fitrl.envs.geometry import SHAPES, Polygon, make_cross_section
from fitrl.envs.model_builder import build_cell, set_fit_amount


@pytest.mark.parametrize("shape", SHAPES)
def test_shapes_have_the_nominal_circumscribed_diameter(shape):
    poly = make_cross_section(shape, 0.010)
    assert poly.circumscribed_diameter == pytest.approx(0.010, rel=1e-9)
    assert np.all(poly.apothems > 0)


def test_irregular_hexagon_is_irregular():
    poly = make_cross_section("irregular_hexagon")
    assert poly.num_sides == 6
    assert np.ptp(poly.edge_lengths) > 0.3e-3


def test_non_convex_and_degenerate_polygons_are_rejected():
    with pytest.raises(ValueError, match="convex"):
        Polygon(np.array([[1, 0], [0, 0.2], [-1, 0], [0, 1.0]]) * 1e-3)
    with pytest.raises(ValueError, match="degenerate"):
        Polygon(np.array([[1, 0], [1, 0], [0, 1], [-1, 0]]) * 1e-3)
    with pytest.raises(ValueError, match=r"\[k>=3, 2\]"):
        Polygon(np.array([[1, 0], [0, 1]]) * 1e-3)
    with pytest.raises(ValueError, match="unknown shape"):
        make_cross_section("star")


@pytest.mark.parametrize("fit", [0.25e-3, -0.3e-3, float("nan")])
def test_fit_amount_outside_range_is_rejected(fit):
    with pytest.raises(ValueError, match=r"\[-0.2, 0.2\] mm"):
        check_fit_amount(fit)


def test_fit_amount_moves_each_side_by_apothem_times_relative_size():
    cell = build_cell(SimConfig())
    m = cell.model
    set_fit_amount(m, cell, 0.04e-3)
    shift = m.body_pos[cell.side_body_ids, :2]
    expected = cell.side_apothems * 0.04e-3 / 0.010
    np.testing.assert_allclose(np.einsum("ij,ij->i", shift, cell.side_normals), expected, rtol=1e-12)
    # the hole's circumscribed diameter is d_peg + f
    hole = cell.polygon.scaled(1 + 0.04e-3 / 0.010)
    assert hole.circumscribed_diameter - cell.polygon.circumscribed_diameter == pytest.approx(0.04e-3, rel=1e-9)


def test_peg_mass_is_steel_prism():
    cell = build_cell(SimConfig())
    poly = cell.polygon
    area = 0.5 * abs(np.sum(poly.vertices[:, 0] * np.roll(poly.vertices[:, 1], -1)
                           - np.roll(poly.vertices[:, 0], -1) * poly.vertices[:, 1]))
    assert cell.peg_mass == pytest.approx(area * 5e-3 * 7850, rel=1e-6)
