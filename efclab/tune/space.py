"""The EFC parameter point and the bounded search space, with its normalised (unit-cube) coordinates.

The optimisers work on the unit cube [0, 1]^d of the **free** parameters (those whose bounds differ; equal lower
and upper bounds fix a parameter, e.g. beta = 20 as in the paper's grid, and it then has no coordinate):

- c_sky: log scale (the damping gain acts multiplicatively and spans decades);
- alpha: linear;
- beta: ``"log"`` scale by default, u = ln(1 + beta/beta_ref) / ln(1 + beta_max/beta_ref) (between the bounds),
  which is logarithmic above beta_ref = 1 s/m and reaches beta = 0 exactly at its lower bound. The physics sets
  the scale: the allocation lambda = tanh((beta*v_c)^4) = tanh((v_c/v_lambda)^4) switches at the carbody velocity
  v_lambda = 1/beta, and the useful v_lambda spans decades (0.3 mm/s to 1 m/s for beta 1-3000 s/m); beta = 0
  (v_lambda infinite) is the pure isolation branch, beta -> infinity the pure fractional sky-hook. ``"linear"``
  keeps the paper-box coordinates (the synthetic test objective's shape);
- k_sc (the isolation gain): log scale; fixed at k_s = 3.8e5 N/m (the paper) unless freed (``--free k_sc``).

:meth:`SearchSpace.default` is the tuner's space, wide enough that no search on the shipped models ends on a
bound: c_sky 1e4-1e6 N*s/m, alpha -0.6-0.8, beta 0-3000 s/m (log). :meth:`SearchSpace.paper` is the box of the
paper's grid (c_sky 2e4-3e5, alpha -0.4-0.6, beta 0-50 linear). :meth:`SearchSpace.on_bound` names the free
parameters of a point that lie on (within a tolerance of) a bound, so a result can say its optimum is an
artefact of the box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from efclab.control.strategies import SECONDARY_LATERAL_STIFFNESS_N_PER_M

PARAMETER_NAMES = ("c_sky_Ns_per_m", "alpha", "beta", "k_sc_N_per_m")
# Names a user may give to --free / --fix (the parameter's short name) and the field each stands for.
SHORT_NAMES = {"c_sky": "c_sky_Ns_per_m", "alpha": "alpha", "beta": "beta", "k_sc": "k_sc_N_per_m"}
BETA_SCALES = ("log", "linear")
BETA_REFERENCE_S_PER_M = 1.0  # below it the "log" beta scale is nearly linear (lambda is ~0 there anyway)
ON_BOUND_TOLERANCE = 0.01  # unit-coordinate distance to a bound counted as "on the bound" (1 % of the range)


@dataclass(frozen=True)
class ParameterPoint:
    """One setting of the EFC law (paper Eqs. 25-32).

    Attributes
    ----------
    c_sky_Ns_per_m : gain of the fractional sky-hook branch, N*s/m (> 0)
    alpha : fractional order of the operator D^alpha applied to the carbody velocity, dimensionless
    beta : weighting coefficient of the allocation factor lambda = tanh((beta*v_c)^4), s/m (>= 0)
    k_sc_N_per_m : gain of the isolation branch F = k_sc*y_cf, N/m (>= 0; the paper: k_sc = k_s = 3.8e5)
    """

    c_sky_Ns_per_m: float
    alpha: float
    beta: float
    k_sc_N_per_m: float = SECONDARY_LATERAL_STIFFNESS_N_PER_M

    def __post_init__(self) -> None:
        for name in PARAMETER_NAMES:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise ValueError(f"ParameterPoint.{name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.c_sky_Ns_per_m <= 0:
            raise ValueError(f"ParameterPoint.c_sky_Ns_per_m must be positive, got {self.c_sky_Ns_per_m}")
        if self.beta < 0:
            raise ValueError(f"ParameterPoint.beta must be non-negative, got {self.beta}")
        if self.k_sc_N_per_m < 0:
            raise ValueError(f"ParameterPoint.k_sc_N_per_m must be non-negative, got {self.k_sc_N_per_m}")

    def as_dict(self) -> dict[str, float]:
        return {name: getattr(self, name) for name in PARAMETER_NAMES}

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.c_sky_Ns_per_m, self.alpha, self.beta, self.k_sc_N_per_m)

    def strategy_parameters(self) -> dict[str, float]:
        """The point as EFC's tunable settings (names of :class:`efclab.control.strategies.EnergyFlowControl`)."""
        return {
            "c_sky_Ns_per_m": self.c_sky_Ns_per_m,
            "fractional_order": self.alpha,
            "beta_s_per_m": self.beta,
            "isolation_stiffness_N_per_m": self.k_sc_N_per_m,
        }


@dataclass(frozen=True)
class SearchSpace:
    """Bounds of the search, in physical units, and the map to and from the unit cube of the free parameters.

    Attributes
    ----------
    c_sky_bounds_Ns_per_m : (lower, upper) of c_sky, N*s/m, both > 0 (log scale)
    alpha_bounds : (lower, upper) of the fractional order (linear)
    beta_bounds : (lower, upper) of beta, s/m, lower >= 0
    k_sc_bounds_N_per_m : (lower, upper) of the isolation gain, N/m, both > 0 (log scale); fixed at k_s by default
    beta_scale : "log" (ln(1 + beta/1 s/m), reaches beta = 0) or "linear"

    lower == upper fixes that parameter. The defaults are the tuner's space (see the module notes);
    :meth:`default` adds the ``--free k_sc`` and ``--fix-beta`` variants, :meth:`paper` is the paper's box.
    """

    c_sky_bounds_Ns_per_m: tuple[float, float] = (1.0e4, 1.0e6)
    alpha_bounds: tuple[float, float] = (-0.6, 0.8)
    beta_bounds: tuple[float, float] = (0.0, 3000.0)
    k_sc_bounds_N_per_m: tuple[float, float] = (
        SECONDARY_LATERAL_STIFFNESS_N_PER_M,
        SECONDARY_LATERAL_STIFFNESS_N_PER_M,
    )
    beta_scale: str = "log"

    def __post_init__(self) -> None:
        for name in ("c_sky_bounds_Ns_per_m", "alpha_bounds", "beta_bounds", "k_sc_bounds_N_per_m"):
            bounds = tuple(float(value) for value in getattr(self, name))
            if len(bounds) != 2 or not all(math.isfinite(value) for value in bounds) or bounds[0] > bounds[1]:
                raise ValueError(f"SearchSpace.{name} must be (lower, upper) with lower <= upper, got {bounds}")
            object.__setattr__(self, name, bounds)
        if self.c_sky_bounds_Ns_per_m[0] <= 0:
            raise ValueError("SearchSpace.c_sky_bounds_Ns_per_m must be positive (c_sky is searched in log scale)")
        if self.k_sc_bounds_N_per_m[0] <= 0:
            raise ValueError("SearchSpace.k_sc_bounds_N_per_m must be positive (k_sc is searched in log scale)")
        if self.beta_bounds[0] < 0:
            raise ValueError("SearchSpace.beta_bounds must be non-negative")
        if self.beta_scale not in BETA_SCALES:
            raise ValueError(f"SearchSpace.beta_scale must be one of {', '.join(BETA_SCALES)}, got {self.beta_scale!r}")

    @classmethod
    def default(cls, free_k_sc: bool = False, fix_beta: float | None = None) -> SearchSpace:
        """The tuner's space: c_sky 1e4-1e6 N*s/m, alpha -0.6-0.8, beta 0-3000 s/m (log); k_sc 3.8e4-3.8e6 N/m
        (0.1-10 k_s) when ``free_k_sc``; ``fix_beta`` holds beta."""
        k_s = SECONDARY_LATERAL_STIFFNESS_N_PER_M
        space = cls()
        return cls(
            c_sky_bounds_Ns_per_m=space.c_sky_bounds_Ns_per_m,
            alpha_bounds=space.alpha_bounds,
            beta_bounds=space.beta_bounds if fix_beta is None else (fix_beta, fix_beta),
            k_sc_bounds_N_per_m=(0.1 * k_s, 10.0 * k_s) if free_k_sc else (k_s, k_s),
        )

    @classmethod
    def paper(cls) -> SearchSpace:
        """The box of the paper's grid (§5.3.3), beta 0-50 s/m on a linear scale (the session-1 tuner's space)."""
        return cls(
            c_sky_bounds_Ns_per_m=(2.0e4, 3.0e5), alpha_bounds=(-0.4, 0.6), beta_bounds=(0.0, 50.0), beta_scale="linear"
        )

    @property
    def free(self) -> tuple[str, ...]:
        """Names of the parameters the bounds leave free, in :data:`PARAMETER_NAMES` order."""
        return tuple(
            name for name, (lower, upper) in zip(PARAMETER_NAMES, self._bounds(), strict=True) if lower != upper
        )

    @property
    def dimension(self) -> int:
        """Number of free parameters: the length of a unit-coordinate vector."""
        return len(self.free)

    def _bounds(self) -> tuple[tuple[float, float], ...]:
        return (self.c_sky_bounds_Ns_per_m, self.alpha_bounds, self.beta_bounds, self.k_sc_bounds_N_per_m)

    def _beta_coordinate(self, beta: float) -> float:
        return math.log1p(beta / BETA_REFERENCE_S_PER_M) if self.beta_scale == "log" else beta

    def _beta_value(self, coordinate: float) -> float:
        return BETA_REFERENCE_S_PER_M * math.expm1(coordinate) if self.beta_scale == "log" else coordinate

    def _transformed_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of all four parameters in the scaled coordinates (log c_sky, alpha, scaled beta, log k_sc)."""
        c, a, b, k = self._bounds()
        lower = np.array([math.log(c[0]), a[0], self._beta_coordinate(b[0]), math.log(k[0])])
        upper = np.array([math.log(c[1]), a[1], self._beta_coordinate(b[1]), math.log(k[1])])
        return lower, upper

    def _free_mask(self) -> np.ndarray:
        return np.array([name in self.free for name in PARAMETER_NAMES])

    def to_unit(self, point: ParameterPoint) -> np.ndarray:
        """Normalised coordinates of the free parameters of ``point`` (in [0, 1]^d when inside the bounds)."""
        lower, upper = self._transformed_bounds()
        scaled = np.array(
            [
                math.log(point.c_sky_Ns_per_m),
                point.alpha,
                self._beta_coordinate(point.beta),
                math.log(point.k_sc_N_per_m) if point.k_sc_N_per_m > 0 else -math.inf,
            ]
        )
        mask = self._free_mask()
        return (scaled[mask] - lower[mask]) / (upper[mask] - lower[mask])

    def from_unit(self, unit: np.ndarray) -> ParameterPoint:
        """The parameter point at normalised coordinates ``unit`` of the free parameters (clipped to the cube)."""
        unit = np.clip(np.asarray(unit, dtype=float).reshape(-1), 0.0, 1.0)
        if unit.size != self.dimension:
            raise ValueError(f"SearchSpace.from_unit: expected {self.dimension} coordinates, got {unit.size}")
        lower, upper = self._transformed_bounds()
        scaled = lower.copy()  # a fixed parameter sits at its (single) bound
        mask = self._free_mask()
        scaled[mask] = lower[mask] + unit * (upper[mask] - lower[mask])
        faces = np.full(len(PARAMETER_NAMES), math.nan)
        faces[mask] = unit
        physical = []
        for index, bounds in enumerate(self._bounds()):
            if faces[index] == 0.0 or faces[index] == 1.0:
                value = bounds[int(faces[index])]  # exact bounds on the cube's faces (exp(log(x)) need not be x)
            elif index == 0 or index == 3:
                value = math.exp(scaled[index])
            elif index == 2:
                value = self._beta_value(scaled[index])
            else:
                value = float(scaled[index])
            physical.append(min(max(value, bounds[0]), bounds[1]))
        return ParameterPoint(*physical)

    def contains(self, point: ParameterPoint) -> bool:
        return all(
            lower <= value <= upper for value, (lower, upper) in zip(point.as_tuple(), self._bounds(), strict=True)
        )

    def on_bound(self, point: ParameterPoint, tolerance: float = ON_BOUND_TOLERANCE) -> dict[str, str]:
        """{name: "lower" | "upper"} for each free parameter within ``tolerance`` (unit coordinates) of a bound."""
        hits = {}
        for name, coordinate in zip(self.free, self.to_unit(point), strict=True):
            if coordinate <= tolerance:
                hits[name] = "lower"
            elif coordinate >= 1.0 - tolerance:
                hits[name] = "upper"
        return hits

    def as_dict(self) -> dict[str, list[float] | str]:
        return {
            "c_sky_bounds_Ns_per_m": list(self.c_sky_bounds_Ns_per_m),
            "alpha_bounds": list(self.alpha_bounds),
            "beta_bounds": list(self.beta_bounds),
            "k_sc_bounds_N_per_m": list(self.k_sc_bounds_N_per_m),
            "beta_scale": self.beta_scale,
        }

    @classmethod
    def from_dict(cls, mapping: dict) -> SearchSpace:
        """Inverse of :meth:`as_dict` (files written before k_sc and beta_scale existed read as the paper box)."""
        values = {key: (value if key == "beta_scale" else tuple(value)) for key, value in mapping.items()}
        values.setdefault("beta_scale", "linear")
        return cls(**values)
