"""The leaf-area grid of a far tile's ground: where each card's area lands, and bad input."""
import numpy as np
import pytest

from shared.render.canopy import leaf_area_grid


def test_leaf_area_lands_in_the_cell_under_each_card():
    # two horizontal 1 m x 1 m squares (2 triangles each) at 5 m and 7 m, over cells (0, 0) and (3, 1) of a 4 m box
    sq = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1]], float)
    pos = np.vstack([sq + (0.0, 5.0, 0.0), sq + (3.0, 7.0, 1.0), [[0.0, 0.0, 0.0]]])   # + a point on the floor
    tris = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    lai, h = leaf_area_grid(pos, tris, np.array([1.0, 1.0, 0.5, 0.5]), (0.0, 0.0), (4.0, 4.0), grid=4)
    assert lai[0, 0] == pytest.approx(1.0) and lai[1, 3] == pytest.approx(0.5)   # rows along z
    assert lai.sum() == pytest.approx(1.5)
    assert h == pytest.approx((1.0 * 5.0 + 0.5 * 7.0) / 1.5)   # weighted by leaf area, above the floor


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="fill has 1 values for 2 triangles"):
        leaf_area_grid(np.zeros((3, 3)), np.zeros((2, 3), int), np.ones(1), (0, 0), (1, 1))
    with pytest.raises(ValueError, match="size"):
        leaf_area_grid(np.zeros((3, 3)), np.zeros((1, 3), int), np.ones(1), (0, 0), (0, 1))
