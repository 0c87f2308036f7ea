"""Joint output-error fit of the modified Bouc–Wen model (paper Eq. 34) to sine tests at several currents.

Formulation (CasADi + IPOPT, multiple shooting):

- decision variables, all of order one: the law's parameters in normalised coordinates (logarithms of F_y,
  c0, c1 at node currents relative to data-based references, log z_y, r, k1 relative to F/X) and the states
  (z/z_y, y/10 mm) at a shooting node every ``shooting_interval`` samples of every test;
- one compiled CasADi function advances one sample (RK4, ``substeps`` per sample, motion interpolated linearly
  within the sample; generated to C with its Jacobian and cached); chained over each interval, continuity
  constraints join the intervals;
- the measurement model: the force simulated on the test's *unsmoothed* motion is passed through the source's
  moving average when the test says it was smoothed (``moving_average_samples``, see
  :mod:`efclab.identify.smoothing`);
- objective: sum over tests of ||F_model - F_measured||^2 / ||F_measured - mean||^2 after a warm-up, so that
  every test weighs the same in fit-% terms; Gauss–Newton Hessian; several starts drawn up front from one
  generator, each capped in iterations and time, failures recorded.

Parameterisation: A = 1 (fixed: it is redundant), n = 2. The yield displacement z_y (the |z| of saturation,
z_y^2 = A/(gamma + xi)) and the shape ratio r = xi/gamma replace gamma and xi, and the yield force
F_y = alpha z_y replaces alpha: they are what the loops show (the force turns over at F_y within z_y of a
reversal), and alpha and z_y alone are correlated -0.99. F_y, c0 and c1 follow a law in current
(``HysteresisFitSettings.laws``: polynomial or exponential of a polynomial, through their values at equally
spaced node currents), optionally constrained not to decrease with current; k0, k1 >= 0 are constants. The
post-yield damping is shear-thinning, c0 / sqrt(1 + (b v)^2), with log b a polynomial in current
(``thinning_degree``; default one constant b) or absent (None: Eq. 34's linear c0). The defaults (F_y
quadratic, c0 exp-quadratic, c1 exp-linear, monotone, one b, k0 = 0) were chosen on the shipped data, see
docs/identify.md.

After the fit: per-test fit % and RMSE (re-simulated from rest, so the states are not fitted to the scored
data), and standard errors of the parameters from the Gauss–Newton Hessian of the single-shooting residuals
(with the initial states as nuisance parameters), also corrected for the residuals' autocorrelation.
"""

from __future__ import annotations

import functools
import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from efclab.backend import CASADI
from efclab.errors import EfclabError, InputError
from efclab.identify.measurements import DamperTest
from efclab.identify.smoothing import moving_average, moving_average_matrix, undo_moving_average
from efclab.models.damper.mr_damper import (
    CurrentLaw,
    HysteresisParameters,
    hysteresis_force,
    hysteresis_rates,
    rk4_over_sample,
)

LOGGER = logging.getLogger(__name__)

# Parameters whose dependence on current the law shapes: the yield force F_y = alpha z_y (what the loops show;
# alpha itself is F_y/z_y), c0 and c1. Each is "polynomial" (p = sum c_k i^k) or "exponential"
# (p = exp(sum c_k i^k)) of a degree; the defaults were chosen on the shipped data (docs/identify.md).
CURRENT_DEPENDENT = ("yield_force_N", "c0_Ns_per_m", "c1_Ns_per_m")
LAW_FORMS = ("polynomial", "exponential")
DEFAULT_LAWS = {
    "yield_force_N": ("polynomial", 2),
    "c0_Ns_per_m": ("exponential", 2),
    "c1_Ns_per_m": ("exponential", 1),
}
MOVING_AVERAGE_KEY = "moving_average_samples"
# Damping on the y nodes of the Gauss-Newton Hessian (see HysteresisProblem), relative to the objective.
NODE_DAMPING = 1e-7


def fit_percent(measured: np.ndarray, model: np.ndarray) -> float:
    """fit = 100 (1 - ||y - y_hat|| / ||y - mean(y)||), %."""
    measured = np.asarray(measured, dtype=float)
    spread = float(np.linalg.norm(measured - measured.mean()))
    return float(100.0 * (1.0 - np.linalg.norm(measured - np.asarray(model)) / spread)) if spread > 0 else math.nan


def rmse(measured: np.ndarray, model: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.asarray(measured) - np.asarray(model)) ** 2)))


@dataclass(frozen=True)
class HysteresisFitSettings:
    """Settings of the joint fit.

    Attributes
    ----------
    laws : form ("polynomial" or "exponential") and degree in current of the yield force, c0 and c1
    starts : number of starts (the first from the data-based guess, the others perturbed around it)
    substeps : RK4 steps per sample
    shooting_interval : samples per shooting interval
    warm_up_s : the first seconds of each test are simulated but not scored (rig start-up, source smoothing
        start, unknown initial state)
    fit_duration_s : at most this much of each test (after the warm-up) enters the fit, s (3 cycles at 1 Hz:
        the loops repeat, and the figures are scored on the whole test); None: all of it
    fit_k0, fit_k1 : fit the stiffness k0 (of the Bouc–Wen branch) and k1 (the accumulator), both >= 0;
        unfitted ones are 0. Defaults chosen on the shipped data (docs/identify.md)
    max_iterations : IPOPT iteration limit per start
    max_seconds_per_start : IPOPT wall-time limit per start, s (a start that wanders off costs no more)
    start_spread : standard deviation of the log-perturbation of the starts around the data-based guess
    compiled : compile the interval function and its Jacobian to native code (cached); False: CasADi's VM
    monotone : constrain F_y, c0 and c1 not to decrease with current anywhere in 0–1 A (a physical prior the
        free per-current fits support; without it the best quadratic c0 turns down above 0.85 A and the
        force, extrapolated beyond the tested velocities, stops rising with current: no inverse model)
    thinning_degree : the shear-thinning post-yield damping c0 / sqrt(1 + (b v)^2) with b = 1/v_s the
        exponential of a polynomial of this degree in current (0: one b for all currents); None: c0 linear
        (Eq. 34 as published). Default 0, chosen on the held-out 3 Hz tests (docs/identify.md)
    """

    laws: Mapping[str, tuple[str, int]] = field(default_factory=lambda: dict(DEFAULT_LAWS))
    starts: int = 4
    substeps: int = 4
    shooting_interval: int = 200
    warm_up_s: float = 1.0
    fit_duration_s: float | None = 3.0
    fit_k0: bool = False
    fit_k1: bool = True
    max_iterations: int = 80
    max_seconds_per_start: float = 20.0
    start_spread: float = 0.5
    compiled: bool = True
    monotone: bool = True
    thinning_degree: int | None = 0

    def __post_init__(self) -> None:
        unknown = sorted(set(self.laws) - set(CURRENT_DEPENDENT))
        if unknown:
            raise ValueError(f"HysteresisFitSettings.laws: unknown parameter(s) {', '.join(unknown)}")
        for name in CURRENT_DEPENDENT:
            form, degree = self.law(name)
            if form not in LAW_FORMS:
                raise ValueError(f"HysteresisFitSettings.laws[{name}]: form must be one of {', '.join(LAW_FORMS)}")
            if not isinstance(degree, int) or not 0 <= degree <= 4:
                raise ValueError(f"HysteresisFitSettings.laws[{name}]: degree must be an integer in 0..4")
        for name in ("starts", "substeps", "shooting_interval", "max_iterations"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"HysteresisFitSettings.{name} must be a positive integer, got {value!r}")
        if not (math.isfinite(self.warm_up_s) and self.warm_up_s >= 0):
            raise ValueError("HysteresisFitSettings.warm_up_s must be >= 0")
        if self.fit_duration_s is not None and not self.fit_duration_s > 0:
            raise ValueError("HysteresisFitSettings.fit_duration_s must be positive or None")
        if not self.max_seconds_per_start > 0:
            raise ValueError("HysteresisFitSettings.max_seconds_per_start must be positive")
        if not self.start_spread >= 0:
            raise ValueError("HysteresisFitSettings.start_spread must be >= 0")
        if self.thinning_degree is not None and (
            not isinstance(self.thinning_degree, int) or not 0 <= self.thinning_degree <= 2
        ):
            raise ValueError("HysteresisFitSettings.thinning_degree must be None or an integer in 0..2")

    def law(self, name: str) -> tuple[str, int]:
        form, degree = self.laws.get(name, ("polynomial", 0))
        return str(form), degree

    def degree(self, name: str) -> int:
        return int(self.law(name)[1])

    def to_json(self) -> dict[str, Any]:
        return {
            "laws": {name: list(self.law(name)) for name in CURRENT_DEPENDENT},
            "starts": self.starts,
            "substeps": self.substeps,
            "shooting_interval": self.shooting_interval,
            "warm_up_s": self.warm_up_s,
            "fit_duration_s": self.fit_duration_s,
            "fit_k0": self.fit_k0,
            "fit_k1": self.fit_k1,
            "max_iterations": self.max_iterations,
            "max_seconds_per_start": self.max_seconds_per_start,
            "start_spread": self.start_spread,
            "compiled": self.compiled,
            "monotone": self.monotone,
            "thinning_degree": self.thinning_degree,
        }


# ----------------------------------------------------------------------------------------------------------------
# The test as the model sees it: unsmoothed motion in, the (smoothed) measured force to compare with


@dataclass(frozen=True, eq=False)
class PreparedTest:
    """A sine test ready for the fit: model input, the measurement model and the scored samples."""

    test: DamperTest
    displacement_m: np.ndarray  # model input (unsmoothed when the source smoothed)
    velocity_m_per_s: np.ndarray
    moving_average_samples: int
    first_scored: int  # index of the first scored sample

    @property
    def current_A(self) -> float:
        return self.test.mean_current_A


def moving_average_samples(test: DamperTest) -> int:
    """The source's moving-average length recorded in the test's metadata (1: none)."""
    text = test.metadata.get(MOVING_AVERAGE_KEY, "1")
    try:
        samples = int(text)
    except ValueError:
        raise InputError(f"{test.source or test.name}: '# {MOVING_AVERAGE_KEY}: {text}' is not an integer") from None
    if samples < 1 or samples > test.sample_count // 4:
        raise InputError(f"{test.source or test.name}: '# {MOVING_AVERAGE_KEY}: {samples}' out of range")
    return samples


def prepare_test(test: DamperTest, warm_up_s: float) -> PreparedTest:
    """Recover the unsmoothed motion if the source smoothed it, and find the first scored sample."""
    samples = moving_average_samples(test)
    if samples > 1:
        displacement = undo_moving_average(test.displacement_m, samples)
        velocity = np.gradient(displacement, test.time_s)
    else:
        displacement, velocity = test.displacement_m, test.velocity_m_per_s
    first = int(np.searchsorted(test.time_s - test.time_s[0], warm_up_s))
    first = max(first, samples - 1)
    if test.sample_count - first < 20:
        raise InputError(
            f"{test.source or test.name}: shorter than the warm-up of {warm_up_s:g} s plus 20 samples; "
            "use a shorter --warm-up-s"
        )
    return PreparedTest(test, displacement, velocity, samples, first)


def measurement_model(prepared: PreparedTest, force_N: np.ndarray) -> np.ndarray:
    """What the rig would have recorded for a simulated force: the source's moving average, if any."""
    return moving_average(force_N, prepared.moving_average_samples)


# ----------------------------------------------------------------------------------------------------------------
# The law in normalised coordinates


@dataclass(frozen=True)
class _Scales:
    force_N: float
    velocity_m_per_s: float
    displacement_m: float
    yield_displacement_m: float = 3.0e-4


class LawParameterisation:
    """Maps the normalised decision vector theta to the law and back, for given laws and scales.

    theta holds, for F_y, c0 and c1, the logarithms of their values at equally spaced node currents relative to
    a reference; the law passes through the nodes (in value for a polynomial law, in logarithm for an
    exponential one). Then log(z_y / 0.3 mm), r = xi/gamma, and k0, k1 relative to F/X.
    """

    def __init__(self, settings: HysteresisFitSettings, scales: _Scales):
        self.settings = settings
        self.scales = scales
        self.node_currents = {name: np.linspace(0.0, 1.0, settings.degree(name) + 1) for name in CURRENT_DEPENDENT}
        self.references = {
            "yield_force_N": scales.force_N,
            "c0_Ns_per_m": scales.force_N / scales.velocity_m_per_s,
            "c1_Ns_per_m": scales.force_N / scales.velocity_m_per_s,
        }
        self.stiffness_reference_N_per_m = scales.force_N / scales.displacement_m
        names: list[str] = []
        for name in CURRENT_DEPENDENT:
            names += [f"log_{name}@{i:g}A" for i in self.node_currents[name]]
        names += ["log_yield_displacement", "shape_ratio"]
        self.thinning_node_currents = (
            np.zeros(0) if settings.thinning_degree is None else np.linspace(0.0, 1.0, settings.thinning_degree + 1)
        )
        # b = 1/v_s relative to 1/(the largest tested velocity): b_ref v = 1 at the fastest sample
        self.thinning_reference_s_per_m = 1.0 / scales.velocity_m_per_s
        names += [f"log_c0_thinning@{i:g}A" for i in self.thinning_node_currents]
        if settings.fit_k0:
            names.append("k0_scaled")
        if settings.fit_k1:
            names.append("k1_scaled")
        self.names = tuple(names)

    @property
    def size(self) -> int:
        return len(self.names)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lower, upper = [], []
        for name in self.names:
            if name == "log_yield_displacement":
                # below ~30 um the z equation (rate ~2|u|/z_y) outruns the RK4 substeps
                lower.append(math.log(3e-5 / self.scales.yield_displacement_m))
                upper.append(math.log(5e-3 / self.scales.yield_displacement_m))
            elif name == "shape_ratio":
                lower.append(-0.95)
                upper.append(0.95)
            elif name.endswith("_scaled"):
                lower.append(0.0)
                upper.append(20.0)
            elif name.startswith("log_c0_thinning"):
                # from negligible (b v < 0.003 at the tested velocities) to v_s = a twentieth of them
                lower.append(-6.0)
                upper.append(3.0)
            else:
                # F_y, c0, c1 within a factor e^-6 .. e^5 of their data-based reference
                lower.append(-6.0)
                upper.append(5.0)
        return np.asarray(lower), np.asarray(upper)

    def _coefficients(self, name: str, log_nodes: Any, exp: Any) -> Any:
        """Coefficients (increasing powers) of the law through the nodes: of p, or of log p if exponential."""
        nodes = self.node_currents[name]
        inverse = np.linalg.inv(np.vander(nodes, increasing=True))
        form = self.settings.law(name)[0]
        values = (
            log_nodes + math.log(self.references[name])
            if form == "exponential"
            else (self.references[name] * exp(log_nodes))
        )
        return [_dot(inverse[k], values) for k in range(nodes.size)]

    def _value(self, name: str, coefficients: Sequence[Any], current_A: float, exp: Any) -> Any:
        polynomial = _dot(np.array([current_A**k for k in range(len(coefficients))]), coefficients)
        return exp(polynomial) if self.settings.law(name)[0] == "exponential" else polynomial

    def split(self, theta: Any) -> dict[str, Any]:
        """Named pieces of theta (works on numpy arrays and CasADi symbols)."""
        pieces: dict[str, Any] = {}
        offset = 0
        for name in CURRENT_DEPENDENT:
            count = self.settings.degree(name) + 1
            pieces[name] = theta[offset : offset + count]
            offset += count
        pieces["log_yield"] = theta[offset]
        pieces["shape_ratio"] = theta[offset + 1]
        offset += 2
        count = self.thinning_node_currents.size
        pieces["log_thinning"] = theta[offset : offset + count]
        offset += count
        for name, fitted in (("k0", self.settings.fit_k0), ("k1", self.settings.fit_k1)):
            if fitted:
                pieces[name] = theta[offset] * self.stiffness_reference_N_per_m
                offset += 1
            else:
                pieces[name] = 0.0 * theta[0]
        return pieces

    def slopes(self, theta: Any, points: int = 11) -> Any:
        """d/di of F_y, c0 and c1 (of their logarithm for an exponential law) at ``points`` currents in 0–1 A,
        divided by the reference values: all >= 0 means the parameters never decrease with current."""
        import casadi

        exp = self._exp(theta)
        pieces = self.split(theta)
        slopes = []
        for name in CURRENT_DEPENDENT:
            coefficients = self._coefficients(name, pieces[name], exp)
            scale = 1.0 if self.settings.law(name)[0] == "exponential" else 1.0 / self.references[name]
            for current in np.linspace(0.0, 1.0, points):
                derivative = 0.0
                for k in range(1, len(coefficients)):
                    derivative = derivative + k * coefficients[k] * current ** (k - 1)
                slopes.append(scale * derivative)
        return casadi.vertcat(*slopes) if isinstance(theta, casadi.MX | casadi.SX) else np.asarray(slopes)

    @staticmethod
    def _exp(theta: Any):
        import casadi

        return casadi.exp if isinstance(theta, casadi.MX | casadi.SX) else np.exp

    def parameters_at(self, theta: Any, current_A: float) -> HysteresisParameters:
        """Eq. 34's parameters at a current, from theta (symbolic or numeric)."""
        exp = self._exp(theta)
        pieces = self.split(theta)
        values = {
            name: self._value(name, self._coefficients(name, pieces[name], exp), current_A, exp)
            for name in CURRENT_DEPENDENT
        }
        yield_displacement = self.scales.yield_displacement_m * exp(pieces["log_yield"])
        ratio = pieces["shape_ratio"]
        gamma = 1.0 / (yield_displacement**2 * (1.0 + ratio))  # A = 1: z_y^2 = A/(gamma + xi)
        thinning = 0.0 * pieces["log_yield"]
        if self.thinning_node_currents.size:
            coefficients = self._thinning_coefficients(pieces["log_thinning"])
            thinning = exp(_dot(np.array([current_A**k for k in range(len(coefficients))]), coefficients))
        return HysteresisParameters(
            alpha_N_per_m=values["yield_force_N"] / yield_displacement,
            gamma_per_m2=gamma,
            xi_per_m2=ratio * gamma,
            c0_Ns_per_m=values["c0_Ns_per_m"],
            c1_Ns_per_m=values["c1_Ns_per_m"],
            k0_N_per_m=pieces["k0"],
            k1_N_per_m=pieces["k1"],
            c0_thinning_s_per_m=thinning,
        )

    def _thinning_coefficients(self, log_nodes: Any) -> list[Any]:
        """Coefficients (increasing powers) of log b through the node values of theta."""
        nodes = self.thinning_node_currents
        inverse = np.linalg.inv(np.vander(nodes, increasing=True))
        values = [log_nodes[k] + math.log(self.thinning_reference_s_per_m) for k in range(nodes.size)]
        return [_dot(inverse[k], values) for k in range(nodes.size)]

    def law(self, theta: np.ndarray) -> CurrentLaw:
        """The CurrentLaw (paper form: alpha, gamma, xi, c0, c1, k0, k1) of a numeric theta."""
        theta = np.asarray(theta, dtype=float)
        pieces = self.split(theta)
        yield_displacement = self.scales.yield_displacement_m * math.exp(pieces["log_yield"])
        coefficients = {
            name: [float(c) for c in self._coefficients(name, pieces[name], np.exp)] for name in CURRENT_DEPENDENT
        }
        alpha = coefficients.pop("yield_force_N")
        exponential = [name for name in ("c0_Ns_per_m", "c1_Ns_per_m") if self.settings.law(name)[0] == "exponential"]
        if self.settings.law("yield_force_N")[0] == "exponential":
            alpha[0] -= math.log(yield_displacement)
            exponential.append("alpha_N_per_m")
        else:
            alpha = [c / yield_displacement for c in alpha]
        at_zero = self.parameters_at(theta, 0.0)
        thinning: tuple[float, ...] = (0.0,)
        if self.thinning_node_currents.size:
            thinning = tuple(float(c) for c in self._thinning_coefficients(pieces["log_thinning"]))
            exponential.append("c0_thinning_s_per_m")
        return CurrentLaw(
            alpha_N_per_m=tuple(alpha),
            gamma_per_m2=(float(at_zero.gamma_per_m2),),
            xi_per_m2=(float(at_zero.xi_per_m2),),
            c0_Ns_per_m=tuple(coefficients["c0_Ns_per_m"]),
            c1_Ns_per_m=tuple(coefficients["c1_Ns_per_m"]),
            k0_N_per_m=(max(float(pieces["k0"]), 0.0) + 0.0,),
            k1_N_per_m=(max(float(pieces["k1"]), 0.0) + 0.0,),
            c0_thinning_s_per_m=thinning,
            exponential=tuple(sorted(exponential)),
        )

    def physical(self, theta: Any) -> tuple[list[str], list[str], Any]:
        """(names, units, values) of the reported parameters: node values, z_y, r, gamma, xi, k0, k1."""
        exp = self._exp(theta)
        pieces = self.split(theta)
        names, units, values = [], [], []
        unit_of = {"yield_force_N": "N", "c0_Ns_per_m": "N*s/m", "c1_Ns_per_m": "N*s/m"}
        for name in CURRENT_DEPENDENT:
            for k, current in enumerate(self.node_currents[name]):
                names.append(f"{name}(i={current:g} A)")
                units.append(unit_of[name])
                values.append(self.references[name] * exp(pieces[name][k]))
        yield_displacement = self.scales.yield_displacement_m * exp(pieces["log_yield"])
        gamma = 1.0 / (yield_displacement**2 * (1.0 + pieces["shape_ratio"]))
        names += ["yield_displacement_m", "shape_ratio_xi_over_gamma", "gamma_per_m2", "xi_per_m2"]
        units += ["m", "1", "1/m^2", "1/m^2"]
        values += [yield_displacement, pieces["shape_ratio"], gamma, pieces["shape_ratio"] * gamma]
        for k, current in enumerate(self.thinning_node_currents):
            names.append(f"c0_saturation_velocity_m_per_s(i={current:g} A)")
            units.append("m/s")
            values.append(exp(-pieces["log_thinning"][k]) / self.thinning_reference_s_per_m)
        for name, fitted in (("k0", self.settings.fit_k0), ("k1", self.settings.fit_k1)):
            if fitted:
                names.append(f"{name}_N_per_m")
                units.append("N/m")
                values.append(pieces[name])
        return names, units, values

    def initial_guess(self, tests: Sequence[PreparedTest]) -> np.ndarray:
        """A guess from the data: F_y ~0.8 max|F|, c0 ~0.3 max|F|/max|v|, c1 ~4 max|F|/max|v|, z_y 0.3 mm."""
        currents = np.array([p.current_A for p in tests])
        order = np.argsort(currents)
        force = np.array([np.max(np.abs(p.test.force_N)) for p in tests])[order]
        velocity = np.array([np.max(np.abs(p.velocity_m_per_s)) for p in tests])[order]
        currents = currents[order]
        guesses = {
            "yield_force_N": 0.8 * force,
            "c0_Ns_per_m": 0.3 * force / velocity,
            "c1_Ns_per_m": 4.0 * force / velocity,
        }
        theta = []
        for name in CURRENT_DEPENDENT:
            at_nodes = np.interp(self.node_currents[name], currents, guesses[name])
            theta += list(np.log(at_nodes / self.references[name]))
        theta += [0.0, 0.0]
        theta += [0.0] * self.thinning_node_currents.size
        theta += [0.02] * (int(self.settings.fit_k0) + int(self.settings.fit_k1))
        return np.asarray(theta)


def _dot(weights: np.ndarray, vector: Any) -> Any:
    total = 0.0
    for k, weight in enumerate(weights):
        total = total + float(weight) * vector[k]
    return total


# ----------------------------------------------------------------------------------------------------------------
# CasADi building blocks


# The node states are (z / z_y, y / Y): z relative to the yield displacement z_y = 1/sqrt(gamma + xi) of the
# parameters at hand (so |z/z_y| <= 1 on the hysteresis, whatever theta), y relative to a fixed Y = 10 mm.
# Fixed numbers, so that the compiled sample function does not depend on the data.
INTERNAL_DISPLACEMENT_SCALE_M = 1.0e-2
_PLACEHOLDER = "efclab_compiled_function"  # codegen.PLACEHOLDER_NAME: compile_external renames it and its jac_


# alpha, gamma, xi, c0, c1, k0, k1, c0_thinning (f = 0: see docs/identify.md)
PACKED_PARAMETERS = 8


def _sample_function(substeps: int, sample_time_s: float):
    """casadi.Function (scaled state, [x0, x1, v0, v1], parameters [8]) -> (scaled next state, force there).

    RK4 with ``substeps`` steps per sample, the motion interpolated linearly within the sample.
    """
    import casadi

    state_scaled = casadi.SX.sym("state", 2)
    motion = casadi.SX.sym("motion", 4)
    packed = casadi.SX.sym("parameters", PACKED_PARAMETERS)
    p = HysteresisParameters(*(packed[k] for k in range(7)), c0_thinning_s_per_m=packed[7])
    yield_displacement = 1.0 / casadi.sqrt(p.gamma_per_m2 + p.xi_per_m2)
    scale = casadi.vertcat(yield_displacement, INTERNAL_DISPLACEMENT_SCALE_M)
    x0, x1, v0, v1 = (motion[j] for j in range(4))

    def rate(s, fraction):
        x, v = x0 + (x1 - x0) * fraction, v0 + (v1 - v0) * fraction
        return casadi.vertcat(*hysteresis_rates(CASADI, s[0], s[1], x, v, p))

    s = rk4_over_sample(rate, state_scaled * scale, sample_time_s, substeps)
    force = hysteresis_force(CASADI, s[0], s[1], x1, v1, p)
    return casadi.Function(_PLACEHOLDER, [state_scaled, motion, packed], [s / scale, force])


@functools.lru_cache(maxsize=8)
def sample_function(substeps: int, sample_time_s: float, compiled: bool = True):
    """The sample function, compiled to native code together with its Jacobian (cached on disk by a hash of
    the code), so that CasADi's derivatives of its chains cost one compiled Jacobian per sample. Falls back to
    CasADi's virtual machine (several times slower) when no C compiler works."""

    function = _sample_function(substeps, sample_time_s)
    if not compiled:
        return function
    from efclab.codegen import CompilerSettings, compile_external

    # -O2: the sample function is small and compiled once per (substeps, sample time); -O3 buys nothing here.
    external = compile_external([function, function.jacobian()], CompilerSettings(flags=("-O2",)), "efclab_identify")
    if external is None:
        LOGGER.warning("compiling the Bouc-Wen sample function failed, using CasADi's virtual machine")
        return function
    return external


def _rest_state(displacement_m: float) -> np.ndarray:
    return np.array([0.0, displacement_m / INTERNAL_DISPLACEMENT_SCALE_M])


def _pack(p: HysteresisParameters):
    import casadi

    return casadi.vertcat(
        p.alpha_N_per_m,
        p.gamma_per_m2,
        p.xi_per_m2,
        p.c0_Ns_per_m,
        p.c1_Ns_per_m,
        p.k0_N_per_m,
        p.k1_N_per_m,
        p.c0_thinning_s_per_m,
    )


@dataclass
class _TestBlock:
    prepared: PreparedTest
    start: int  # first simulated sample
    intervals: int
    node_offset: int  # offset of the node states in the decision vector
    scored_rows: np.ndarray  # indices (relative to start) of the scored samples
    weight: float  # 1/||F_scored - mean||


@dataclass(frozen=True)
class StartResult:
    """One start of the fit: where it began, where it ended, and how."""

    start_index: int
    theta_initial: np.ndarray
    theta: np.ndarray
    objective: float
    status: str
    iterations: int
    seconds: float
    success: bool
    variables: np.ndarray | None = None  # the whole decision vector at the end (theta and node states)


@dataclass(frozen=True)
class TestFit:
    """Fit figures of one test."""

    name: str
    source: str
    current_A: float
    used_in_fit: bool
    fit_percent: float
    rmse_N: float
    scored_from_s: float

    def to_json(self) -> dict[str, Any]:
        return {
            "file": self.source or self.name,
            "test": self.name,
            "current_A": self.current_A,
            "used_in_fit": self.used_in_fit,
            "fit_percent": self.fit_percent,
            "rmse_N": self.rmse_N,
            "scored_from_s": self.scored_from_s,
        }


@dataclass(frozen=True)
class HysteresisFitResult:
    """The joint fit: the law, every start, per-test figures and the standard errors."""

    law: CurrentLaw
    settings: HysteresisFitSettings
    theta: np.ndarray
    parameter_names: tuple[str, ...]
    starts: tuple[StartResult, ...]
    tests: tuple[TestFit, ...]
    physical_parameters: tuple[dict[str, Any], ...]
    seconds: float
    correlation_warnings: tuple[str, ...] = ()

    @property
    def best_start(self) -> StartResult:
        return min((s for s in self.starts if math.isfinite(s.objective)), key=lambda s: (not s.success, s.objective))

    def to_json(self) -> dict[str, Any]:
        return {
            "settings": self.settings.to_json(),
            "seconds": self.seconds,
            "tests": [t.to_json() for t in self.tests],
            "parameters": list(self.physical_parameters),
            "correlation_warnings": list(self.correlation_warnings),
            "starts": [
                {
                    "start": s.start_index,
                    "objective": s.objective,
                    "status": s.status,
                    "iterations": s.iterations,
                    "seconds": s.seconds,
                    "success": s.success,
                }
                for s in self.starts
            ],
        }


class HysteresisProblem:
    """The multiple-shooting NLP over a set of prepared sine tests, built once, solved from many starts."""

    def __init__(self, tests: Sequence[PreparedTest], settings: HysteresisFitSettings):
        import casadi

        if not tests:
            raise InputError("identify: no sine tests to fit")
        sample_times = {round(p.test.sample_time_s, 12) for p in tests}
        if len(sample_times) != 1:
            raise InputError(
                "identify: the sine tests of one fit must share a sampling interval (found "
                + ", ".join(f"{t:g} s" for t in sorted(sample_times))
                + ")"
            )
        self.tests = list(tests)
        self.settings = settings
        self.sample_time_s = sample_times.pop()
        scales = _Scales(
            force_N=max(float(np.max(np.abs(p.test.force_N))) for p in tests),
            velocity_m_per_s=max(float(np.max(np.abs(p.velocity_m_per_s))) for p in tests),
            displacement_m=max(float(np.max(np.abs(p.displacement_m))) for p in tests),
        )
        self.scales = scales
        self.law_map = LawParameterisation(settings, scales)
        interval = settings.shooting_interval
        self.sample_function = sample_function(settings.substeps, self.sample_time_s, settings.compiled)
        chain = self.sample_function.mapaccum(interval)

        theta = casadi.MX.sym("theta", self.law_map.size)
        variables = [theta]
        lower_theta, upper_theta = self.law_map.bounds()
        lower, upper = [lower_theta], [upper_theta]
        constraints = []
        residuals = []
        offset = self.law_map.size
        self.blocks: list[_TestBlock] = []
        for prepared in tests:
            samples = prepared.test.sample_count
            start = max(0, prepared.first_scored - (prepared.moving_average_samples - 1) - 20)
            end = samples
            if settings.fit_duration_s is not None:
                end = min(samples, prepared.first_scored + int(round(settings.fit_duration_s / self.sample_time_s)))
            intervals = (end - 1 - start) // interval
            if intervals < 1:
                raise InputError(f"{prepared.test.source or prepared.test.name}: too short for one shooting interval")
            end = start + intervals * interval + 1
            x = prepared.displacement_m[start:end]
            v = prepared.velocity_m_per_s[start:end]
            motion = np.vstack([x[:-1], x[1:], v[:-1], v[1:]])
            nodes = casadi.MX.sym(f"nodes_{len(self.blocks)}", 2, intervals + 1)
            variables.append(casadi.vec(nodes))
            # z/z_y stays within +-1 on the hysteresis; y/Y within the stroke (plus the drift allowed by k0 = 0)
            lower.append(np.tile([-1.5, -20.0], intervals + 1))
            upper.append(np.tile([1.5, 20.0], intervals + 1))
            packed = _pack(self.law_map.parameters_at(theta, prepared.current_A))
            end_states, forces = [], []
            for m in range(intervals):
                states_m, forces_m = chain(
                    nodes[:, m], motion[:, m * interval : (m + 1) * interval], casadi.repmat(packed, 1, interval)
                )
                end_states.append(states_m[:, -1])
                forces.append(forces_m)
            constraints.append(casadi.vec(casadi.horzcat(*end_states) - nodes[:, 1:]))
            forces = casadi.horzcat(*forces)
            # forces at samples start+1 .. end-1; the simulated force at `start` itself is not needed
            simulated = casadi.reshape(forces, intervals * interval, 1)
            relative_rows = np.arange(prepared.first_scored, end) - (start + 1)
            relative_rows = relative_rows[relative_rows >= prepared.moving_average_samples - 1]
            measured = prepared.test.force_N[start + 1 + relative_rows]
            weight = 1.0 / float(np.linalg.norm(measured - measured.mean()))
            matrix = moving_average_matrix(relative_rows, prepared.moving_average_samples, intervals * interval)
            predicted = casadi.mtimes(casadi.DM(matrix.tocsc()), simulated)
            residuals.append(weight * (predicted - measured))
            self.blocks.append(_TestBlock(prepared, start, intervals, offset, relative_rows, weight))
            offset += 2 * (intervals + 1)
        self.variable_count = offset
        self.lower = np.concatenate(lower)
        self.upper = np.concatenate(upper)
        w = casadi.vertcat(*variables)
        residual = casadi.vertcat(*residuals)
        objective = casadi.sumsqr(residual)
        continuity_count = int(sum(c.shape[0] for c in constraints))
        if settings.monotone:
            constraints.append(self.law_map.slopes(theta))
        self.lower_constraints = np.zeros(int(sum(c.shape[0] for c in constraints)))
        self.upper_constraints = np.zeros_like(self.lower_constraints)
        self.upper_constraints[continuity_count:] = np.inf
        nlp = {"x": w, "f": objective, "g": casadi.vertcat(*constraints)}
        # Gauss-Newton Hessian 2 J^T J of the objective, the constraints' curvature left out: far cheaper than
        # the exact second derivatives of every RK4 step, and as good near a small-residual optimum.
        objective_weight = casadi.MX.sym("objective_weight")
        multipliers = casadi.MX.sym("multipliers", nlp["g"].shape[0])
        parameters = casadi.MX.sym("parameters", 0)
        jacobian = casadi.jacobian(residual, w)
        # With k0 = 0 the internal displacement y does not act on the force: a common shift of a test's y nodes
        # is then free. A tiny damping on those nodes keeps the Hessian regular without moving the optimum.
        damping = np.zeros(offset)
        for block in self.blocks:
            damping[block.node_offset + 1 : block.node_offset + 2 * (block.intervals + 1) : 2] = NODE_DAMPING
        gauss_newton = casadi.Function(
            "gauss_newton_hessian",
            [w, parameters, objective_weight, multipliers],
            [
                casadi.triu(
                    2.0 * objective_weight * (casadi.mtimes(jacobian.T, jacobian) + casadi.diag(casadi.DM(damping)))
                )
            ],
            ["x", "p", "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        )
        options = {
            "hess_lag": gauss_newton,
            "show_eval_warnings": False,
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.max_iter": settings.max_iterations,
            "ipopt.max_wall_time": float(settings.max_seconds_per_start),
            "ipopt.tol": 1e-8,
            "ipopt.acceptable_tol": 1e-4,
            "ipopt.acceptable_iter": 3,
            "ipopt.acceptable_obj_change_tol": 1e-6,
            "ipopt.mu_strategy": "adaptive",
        }
        self.solver = casadi.nlpsol("bouc_wen_fit", "ipopt", nlp, options)

    def initial_variables(self, theta: np.ndarray) -> np.ndarray:
        """Decision vector for theta with the node states from a simulation from rest (feasible start)."""
        w = np.zeros(self.variable_count)
        w[: theta.size] = theta
        for block in self.blocks:
            states = self._simulate_nodes(theta, block)
            w[block.node_offset : block.node_offset + states.size] = states.T.ravel()
        return w

    def _simulate_nodes(self, theta: np.ndarray, block: _TestBlock) -> np.ndarray:
        interval = self.settings.shooting_interval
        prepared = block.prepared
        packed = np.asarray(_pack(self.law_map.parameters_at(theta, prepared.current_A)), dtype=float).ravel()
        samples = block.intervals * interval
        x = prepared.displacement_m[block.start : block.start + samples + 1]
        v = prepared.velocity_m_per_s[block.start : block.start + samples + 1]
        motion = np.vstack([x[:-1], x[1:], v[:-1], v[1:]])
        chain = self.sample_function.mapaccum(samples)
        states, _ = chain(_rest_state(x[0]), motion, np.tile(packed[:, None], (1, samples)))
        states = np.column_stack([_rest_state(x[0]), np.asarray(states, dtype=float)])[:, ::interval]
        if not np.all(np.isfinite(states)):
            states = np.column_stack([_rest_state(x[m * interval]) for m in range(block.intervals + 1)])
        return states

    def solve(self, theta_initial: np.ndarray, start_index: int) -> StartResult:
        began = time.perf_counter()
        lower, upper = self.lower, self.upper
        theta_initial = np.clip(theta_initial, lower[: theta_initial.size] + 1e-6, upper[: theta_initial.size] - 1e-6)
        try:
            w0 = self.initial_variables(theta_initial)
            solution = self.solver(x0=w0, lbx=lower, ubx=upper, lbg=self.lower_constraints, ubg=self.upper_constraints)
            stats = self.solver.stats()
            theta = np.asarray(solution["x"], dtype=float).ravel()[: self.law_map.size]
            objective = float(solution["f"])
            status = str(stats.get("return_status", "unknown"))
            success = bool(stats.get("success", False)) or status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
            iterations = int(stats.get("iter_count", -1))
            variables = np.asarray(solution["x"], dtype=float).ravel()
        except RuntimeError as error:  # IPOPT failures are values, not fatal: the next start may do better
            LOGGER.info("start %d failed: %s", start_index, error)
            theta, objective, status, success, iterations = theta_initial, math.inf, f"error: {error}", False, -1
            variables = None
        if not math.isfinite(objective):
            success = False
        seconds = time.perf_counter() - began
        LOGGER.info(
            "start %d: %s, objective %.4g, %d iterations, %.1f s", start_index, status, objective, iterations, seconds
        )
        return StartResult(
            start_index, theta_initial, theta, objective, status, iterations, seconds, success, variables
        )


def draw_starts(problem: HysteresisProblem, settings: HysteresisFitSettings, rng: np.random.Generator) -> np.ndarray:
    """All start points up front: the data-based guess, then log-perturbations of it."""
    guess = problem.law_map.initial_guess(problem.tests)
    lower, upper = problem.law_map.bounds()
    starts = [guess]
    for _ in range(settings.starts - 1):
        perturbed = guess.copy()
        for k, name in enumerate(problem.law_map.names):
            if name == "shape_ratio":
                perturbed[k] = rng.uniform(-0.6, 0.6)
            elif name.endswith("_scaled"):
                perturbed[k] = guess[k] * math.exp(rng.normal(0.0, 1.0))
            else:
                perturbed[k] = guess[k] + rng.normal(0.0, settings.start_spread)
        if settings.monotone:
            # keep the start inside the monotone law: node values of F_y, c0, c1 in increasing order of current
            for name in CURRENT_DEPENDENT:
                block = [k for k, n in enumerate(problem.law_map.names) if n.startswith(f"log_{name}@")]
                perturbed[block] = np.sort(perturbed[block])
        starts.append(np.clip(perturbed, lower, upper))
    return np.array(starts)


def fit_hysteresis(
    tests: Sequence[DamperTest],
    settings: HysteresisFitSettings | None = None,
    rng: np.random.Generator | None = None,
    validation_tests: Sequence[DamperTest] = (),
) -> HysteresisFitResult:
    """Fit the law jointly to sine tests (constant current each); score them and the validation tests.

    Raises
    ------
    InputError : a test with a changing current, no tests, tests that are too short
    EfclabError : when no start converges
    """
    settings = settings or HysteresisFitSettings()
    rng = rng if rng is not None else np.random.default_rng(0)
    began = time.perf_counter()
    for test in tests:
        if not test.constant_current:
            raise InputError(f"{test.source or test.name}: the hysteresis fit needs constant-current (sine) tests")
    prepared = [prepare_test(test, settings.warm_up_s) for test in tests]
    problem = HysteresisProblem(prepared, settings)
    start_points = draw_starts(problem, settings, rng)
    results = [problem.solve(theta, k) for k, theta in enumerate(start_points)]
    finite = [r for r in results if math.isfinite(r.objective)]
    if not finite:
        raise EfclabError("identify: no start of the Bouc–Wen fit converged: " + "; ".join(r.status for r in results))
    # a converged start wins over one stopped by a limit, whatever their objectives
    best = min(finite, key=lambda r: (not r.success, r.objective))
    law = problem.law_map.law(best.theta)
    figures = [score_test(law, p, used_in_fit=True) for p in prepared]
    for test in validation_tests:
        figures.append(score_test(law, prepare_test(test, settings.warm_up_s), used_in_fit=False))
    physical, warnings = standard_errors(problem, best.theta, best.variables)
    return HysteresisFitResult(
        law=law,
        settings=settings,
        theta=best.theta,
        parameter_names=problem.law_map.names,
        starts=tuple(results),
        tests=tuple(figures),
        physical_parameters=tuple(physical),
        seconds=time.perf_counter() - began,
        correlation_warnings=tuple(warnings),
    )


# ----------------------------------------------------------------------------------------------------------------
# Scoring and standard errors


def simulate_law(
    law: CurrentLaw,
    current_A: float,
    time_s: np.ndarray,
    displacement_m: np.ndarray,
    velocity_m_per_s: np.ndarray,
    substeps: int = 4,
) -> np.ndarray:
    """Force of the hysteresis model at a constant current on a motion, from rest (z = 0, y = x0), N."""
    from efclab.models.damper.mr_damper import CurrentLag, MRDamperModel, simulate_force

    # the current is constant, so the lag (settled at it from the start) plays no part
    model = MRDamperModel(law=law, lag=CurrentLag((1e-3,)), force_scale=1.0)
    force, _ = simulate_force(
        model, time_s, displacement_m, velocity_m_per_s, np.full(np.size(time_s), current_A), substeps=substeps
    )
    return force


def predicted_measurement(law: CurrentLaw, prepared: PreparedTest, substeps: int = 4) -> np.ndarray:
    """The force the rig would have recorded according to the model (smoothing included), N."""
    test = prepared.test
    force = simulate_law(
        law, prepared.current_A, test.time_s, prepared.displacement_m, prepared.velocity_m_per_s, substeps
    )
    return measurement_model(prepared, force)


def score_test(law: CurrentLaw, prepared: PreparedTest, used_in_fit: bool) -> TestFit:
    """Fit % and RMSE of a test after its warm-up, the model simulated from rest over the whole test."""
    model = predicted_measurement(law, prepared)
    scored = slice(prepared.first_scored, None)
    test = prepared.test
    return TestFit(
        name=test.name,
        source=test.source,
        current_A=prepared.current_A,
        used_in_fit=used_in_fit,
        fit_percent=fit_percent(test.force_N[scored], model[scored]),
        rmse_N=rmse(test.force_N[scored], model[scored]),
        scored_from_s=float(test.time_s[prepared.first_scored] - test.time_s[0]),
    )


def standard_errors(
    problem: HysteresisProblem, theta: np.ndarray, variables: np.ndarray | None = None
) -> tuple[list[dict[str, Any]], list[str]]:
    """Standard errors of the physical parameters from the Gauss–Newton Hessian J^T J of the weighted residuals.

    J is the sensitivity of the single-shooting residuals to theta and to each test's initial state (nuisance
    parameters, marginalised). sigma^2 = ||r||^2/(n - p). The residuals of a model fit are correlated in time;
    the corrected figure inflates the error by sqrt(n/n_eff), n_eff = n (1 - rho)/(1 + rho) with rho the
    residuals' lag-one autocorrelation. Parameters at a bound get no error (the Hessian does not describe them).
    """
    import casadi

    law_map = problem.law_map
    interval = problem.settings.shooting_interval
    theta_symbol = casadi.MX.sym("theta", law_map.size)
    jacobians, residual_blocks = [], []
    for block in problem.blocks:
        initial = casadi.MX.sym("initial", 2)
        packed = _pack(law_map.parameters_at(theta_symbol, block.prepared.current_A))
        samples = block.intervals * interval
        x = block.prepared.displacement_m[block.start : block.start + samples + 1]
        v = block.prepared.velocity_m_per_s[block.start : block.start + samples + 1]
        motion = np.vstack([x[:-1], x[1:], v[:-1], v[1:]])
        chain = problem.sample_function.mapaccum(samples)
        _, forces = chain(initial, motion, casadi.repmat(packed, 1, samples))
        simulated = casadi.reshape(forces, samples, 1)
        matrix = moving_average_matrix(block.scored_rows, block.prepared.moving_average_samples, samples)
        measured = block.prepared.test.force_N[block.start + 1 + block.scored_rows]
        residual = block.weight * (casadi.mtimes(casadi.DM(matrix.tocsc()), simulated) - measured)
        function = casadi.Function(
            "residual",
            [theta_symbol, initial],
            [residual, casadi.jacobian(residual, casadi.vertcat(theta_symbol, initial))],
        )
        # the state the multiple-shooting solution holds at the test's first node (rest if not given)
        if variables is not None:
            start_state = variables[block.node_offset : block.node_offset + 2]
        else:
            start_state = _rest_state(x[0])
        residual_value, jacobian_value = function(theta, start_state)
        residual_blocks.append(np.asarray(residual_value).ravel())
        jacobians.append(np.asarray(jacobian_value))
    count = law_map.size
    total_columns = count + 2 * len(problem.blocks)
    rows = sum(j.shape[0] for j in jacobians)
    full = np.zeros((rows, total_columns))
    row = 0
    for k, jacobian in enumerate(jacobians):
        full[row : row + jacobian.shape[0], :count] = jacobian[:, :count]
        full[row : row + jacobian.shape[0], count + 2 * k : count + 2 * k + 2] = jacobian[:, count:]
        row += jacobian.shape[0]
    residuals = np.concatenate(residual_blocks)
    lower, upper = law_map.bounds()
    at_bound = (theta - lower < 1e-4 * (upper - lower) + 1e-8) | (upper - theta < 1e-4 * (upper - lower))
    free = np.concatenate([~at_bound, np.ones(2 * len(problem.blocks), dtype=bool)])
    sigma2 = float(residuals @ residuals) / max(rows - int(free.sum()), 1)
    information = full[:, free].T @ full[:, free]
    covariance_free = sigma2 * np.linalg.pinv(information)
    covariance = np.full((total_columns, total_columns), np.nan)
    covariance[np.ix_(free, free)] = covariance_free
    covariance_theta = covariance[:count, :count]
    rho = float(np.corrcoef(residuals[:-1], residuals[1:])[0, 1]) if residuals.size > 2 else 0.0
    rho = min(max(rho, 0.0), 0.999)
    inflation = math.sqrt((1.0 + rho) / (1.0 - rho))
    names, units, values = law_map.physical(theta_symbol)
    value_function = casadi.Function("physical", [theta_symbol], [casadi.vertcat(*values)])
    jacobian_function = casadi.Function(
        "physical_jacobian", [theta_symbol], [casadi.jacobian(casadi.vertcat(*values), theta_symbol)]
    )
    physical_values = np.asarray(value_function(theta), dtype=float).ravel()
    gradient = np.asarray(jacobian_function(theta), dtype=float)
    reported = []
    for k, (name, unit) in enumerate(zip(names, units, strict=True)):
        uses = np.flatnonzero(np.abs(gradient[k]) > 0)
        if np.any(at_bound[uses]):
            error, note = None, "at a bound of the fit: no standard error"
        else:
            variance = float(gradient[k] @ np.nan_to_num(covariance_theta) @ gradient[k])
            error, note = math.sqrt(max(variance, 0.0)), ""
        reported.append(
            {
                "name": name,
                "value": float(physical_values[k]),
                "unit": unit,
                "standard_error": error,
                "standard_error_autocorrelation_corrected": None if error is None else error * inflation,
                "note": note,
            }
        )
    warnings = []
    standard = np.sqrt(np.diag(covariance_theta))
    with np.errstate(invalid="ignore", divide="ignore"):
        correlation = covariance_theta / np.outer(standard, standard)
    for a in range(count):
        for b in range(a + 1, count):
            if np.isfinite(correlation[a, b]) and abs(correlation[a, b]) > 0.98:
                warnings.append(f"{law_map.names[a]} and {law_map.names[b]} correlated {correlation[a, b]:+.3f}")
    return reported, warnings
