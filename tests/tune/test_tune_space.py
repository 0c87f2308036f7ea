import math

import numpy as np
import pytest

from efclab.tune.space import ParameterPoint, SearchSpace


def test_paper_box_maps_to_the_cube_corners_and_back():
    space = SearchSpace.paper()
    assert np.allclose(space.to_unit(ParameterPoint(2e4, -0.4, 0.0)), [0, 0, 0])
    assert np.allclose(space.to_unit(ParameterPoint(3e5, 0.6, 50.0)), [1, 1, 1])
    point = ParameterPoint(1.1e5, 0.2, 20.0)
    back = space.from_unit(space.to_unit(point))
    assert back.c_sky_Ns_per_m == pytest.approx(1.1e5, rel=1e-12)
    assert back.alpha == pytest.approx(0.2, abs=1e-12)
    assert back.beta == pytest.approx(20.0, abs=1e-12)


def test_c_sky_is_logarithmic_the_middle_is_the_geometric_mean():
    middle = SearchSpace.paper().from_unit(np.array([0.5, 0.5, 0.5]))
    assert middle.c_sky_Ns_per_m == pytest.approx(math.sqrt(2e4 * 3e5), rel=1e-12)
    assert middle.alpha == pytest.approx(0.1)
    assert middle.beta == pytest.approx(25.0)


def test_the_default_beta_scale_reaches_zero_and_is_logarithmic_above_one():
    space = SearchSpace()
    assert space.beta_bounds == (0.0, 3000.0) and space.beta_scale == "log"
    assert space.from_unit(np.array([0.5, 0.5, 0.0])).beta == 0.0  # the pure isolation branch is reachable
    assert space.from_unit(np.array([0.5, 0.5, 1.0])).beta == 3000.0
    # log1p scale: equal steps in u multiply 1 + beta by equal factors
    betas = [space.from_unit(np.array([0.5, 0.5, u])).beta for u in (0.4, 0.6, 0.8)]
    assert (1 + betas[1]) / (1 + betas[0]) == pytest.approx((1 + betas[2]) / (1 + betas[1]), rel=1e-9)
    for beta in (0.0, 0.3, 20.0, 2999.0):
        assert space.from_unit(space.to_unit(ParameterPoint(1e5, 0.2, beta))).beta == pytest.approx(beta, abs=1e-9)


def test_points_outside_the_cube_are_clipped():
    space = SearchSpace.paper()
    point = space.from_unit(np.array([1.5, -0.2, 0.5]))
    assert point.c_sky_Ns_per_m == pytest.approx(3e5)
    assert point.alpha == pytest.approx(-0.4)
    assert space.contains(point)


@pytest.mark.parametrize(
    "arguments",
    [(0.0, 0.2, 20.0), (1e5, math.nan, 20.0), (1e5, 0.2, -1.0), (1e5, 0.2, 20.0, -1.0)],
    ids=["zero gain", "nan", "beta<0", "k_sc<0"],
)
def test_invalid_points_are_rejected(arguments):
    with pytest.raises(ValueError):
        ParameterPoint(*arguments)


def test_invalid_bounds_are_rejected():
    with pytest.raises(ValueError, match="lower <= upper"):
        SearchSpace(alpha_bounds=(0.6, -0.4))
    with pytest.raises(ValueError, match="positive"):
        SearchSpace(c_sky_bounds_Ns_per_m=(0.0, 3e5))
    with pytest.raises(ValueError, match="beta_scale"):
        SearchSpace(beta_scale="cubic")


def test_equal_bounds_fix_a_parameter_and_remove_its_coordinate():
    space = SearchSpace.default(fix_beta=20.0)
    assert space.free == ("c_sky_Ns_per_m", "alpha") and space.dimension == 2
    for unit in ([0.3, 0.7], [0.0, 1.0]):
        point = space.from_unit(np.array(unit))
        assert point.beta == 20.0 and point.k_sc_N_per_m == 3.8e5
    assert space.to_unit(ParameterPoint(1e5, 0.2, 20.0)).shape == (2,)
    with pytest.raises(ValueError, match="2 coordinates"):
        space.from_unit(np.array([0.1, 0.2, 0.3]))


def test_freeing_k_sc_adds_a_fourth_logarithmic_coordinate():
    space = SearchSpace.default(free_k_sc=True)
    assert space.free == ("c_sky_Ns_per_m", "alpha", "beta", "k_sc_N_per_m")
    middle = space.from_unit(np.full(4, 0.5))
    assert middle.k_sc_N_per_m == pytest.approx(3.8e5, rel=1e-12)  # geometric mean of 0.1 and 10 k_s
    assert middle.strategy_parameters()["isolation_stiffness_N_per_m"] == middle.k_sc_N_per_m


def test_on_bound_names_the_free_parameters_at_a_bound():
    space = SearchSpace()
    assert space.on_bound(ParameterPoint(1e5, 0.2, 3000.0)) == {"beta": "upper"}
    assert space.on_bound(ParameterPoint(1e4, 0.2, 0.0)) == {"c_sky_Ns_per_m": "lower", "beta": "lower"}
    assert space.on_bound(ParameterPoint(1e5, 0.2, 50.0)) == {}
    # a fixed parameter is never "on a bound": it is not searched
    assert SearchSpace.default(fix_beta=20.0).on_bound(ParameterPoint(1e5, 0.2, 20.0)) == {}


def test_the_space_round_trips_through_its_dict_and_old_files_read_as_the_paper_box():
    space = SearchSpace.default(free_k_sc=True)
    assert SearchSpace.from_dict(space.as_dict()) == space
    old = {"c_sky_bounds_Ns_per_m": [2e4, 3e5], "alpha_bounds": [-0.4, 0.6], "beta_bounds": [0.0, 50.0]}
    assert SearchSpace.from_dict(old) == SearchSpace.paper()
