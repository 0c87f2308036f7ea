"""The hysteresis fit's settings, its model family and the law in normalised coordinates (paper Eq. 34).

Parameterisation: A = 1 (fixed: it is redundant). The yield displacement z_y (the |z| of saturation,
z_y^n = A/(gamma + xi)) and the shape ratio r = xi/gamma replace gamma and xi, and the yield force
F_y = alpha z_y replaces alpha: they are what the loops show (the force turns over at F_y within z_y of a
reversal), and alpha and z_y alone are correlated -0.99. r takes any value above -1 (|z| <= z_y is invariant
for gamma > 0, gamma + xi > 0; r >= 1 included). F_y, c0 and c1 follow a law in current (``laws``: polynomial
or exponential of a polynomial, through their values at equally spaced node currents), optionally constrained
not to decrease with current; k0, k1 >= 0, f >= 0, kf and n (in 1..4) are constants. The post-yield damping
may be shear-thinning, c0 / sqrt(1 + (b v)^2), with log b a polynomial in current (``thinning_degree``) or
absent (None: Eq. 34's linear c0). m_b is not fitted: no test CSV carries an acceleration and the simulators
pass none (at the tested accelerations < 2 m/s^2 a plausible moving mass adds < 1 % of the force).

The named models of :data:`MODEL_FAMILY` are what ``efclab identify --model`` offers; ``auto`` chooses one by
leave-one-series-out cross-validation (:mod:`efclab.identify.selection`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from efclab.models.damper.mr_damper import EXPONENT_RANGE, CurrentLaw, HysteresisParameters

# Parameters whose dependence on current the law shapes: the yield force F_y = alpha z_y (what the loops show;
# alpha itself is F_y/z_y), c0 and c1. Each is "polynomial" (p = sum c_k i^k) or "exponential"
# (p = exp(sum c_k i^k)) of a degree.
CURRENT_DEPENDENT = ("yield_force_N", "c0_Ns_per_m", "c1_Ns_per_m")
LAW_FORMS = ("polynomial", "exponential")
# A parameter closer to a bound of the fit than this fraction of the bound's range is on it: an interior-point
# solver ends a bound-active parameter a small distance ~mu/z off the bound, not on it (the shipped fit: n and f
# within 2e-7 of their range; k0 and k1, which the data determine, 2e-5 and 8e-5: 1e-4 took them for bound-active)
AT_BOUND_FRACTION = 1e-6
DEFAULT_LAWS = {
    "yield_force_N": ("polynomial", 2),
    "c0_Ns_per_m": ("exponential", 2),
    "c1_Ns_per_m": ("exponential", 1),
}
POLYNOMIAL_LAWS = {
    "yield_force_N": ("polynomial", 2),
    "c0_Ns_per_m": ("polynomial", 1),
    "c1_Ns_per_m": ("polynomial", 1),
}


@dataclass(frozen=True)
class HysteresisFitSettings:
    """Settings of the joint fit.

    Attributes
    ----------
    laws : form ("polynomial" or "exponential") and degree in current of the yield force, c0 and c1
    starts : number of starts (the first from the data-based guess, the others perturbed around it)
    substeps : RK4 steps per sample
    shooting_interval : samples per shooting interval
    warm_up_s : the first seconds of each test are simulated but not scored; None: the test's own warm-up (one
        period of a sine, :func:`efclab.identify.scoring.warm_up`)
    fit_duration_s : at most this much of each test (after the warm-up) enters the fit, s; None: all of it
    fit_k0, fit_k1 : fit the stiffness k0 (of the Bouc–Wen branch) and k1 (the accumulator), both >= 0
    fit_tanh : fit f tanh(kf x) (f >= 0); else f = 0
    fit_exponent : fit Eq. 34's exponent n in 1..4; else n = 2 (simulated exactly as z|z|)
    shape_ratio_bounds : bounds of r = xi/gamma (physical range: above -1)
    max_iterations : IPOPT iteration limit per start (the only limit: no wall-time cap, so the result does not
        depend on the machine's load)
    abandon_after_iterations : a start other than the data-based one whose objective after this many iterations
        is still above the data-based start point's (before any iteration) is abandoned: it has not yet reached
        what the first guess gives for free (the full run's drawn start: 1.2 after 30 iterations against 0.51,
        and 1.19 after 100); None: every start runs to IPOPT's end
    start_spread : standard deviation of the log-perturbation of the starts around the data-based guess
    compiled : compile the sample function and its Jacobian to native code (cached); False: CasADi's VM
    monotone : constrain F_y, c0 and c1 not to decrease with current anywhere in 0–1 A (else the force,
        extrapolated beyond the tested velocities, may stop rising with current: no inverse model)
    thinning_degree : the shear-thinning post-yield damping c0 / sqrt(1 + (b v)^2) with log b a polynomial of
        this degree in current (0: one b); None: c0 linear (Eq. 34 as published)
    """

    laws: Mapping[str, tuple[str, int]] = field(default_factory=lambda: dict(DEFAULT_LAWS))
    starts: int = 2
    substeps: int = 4
    shooting_interval: int = 200
    warm_up_s: float | None = None
    fit_duration_s: float | None = 3.0
    fit_k0: bool = True
    fit_k1: bool = True
    fit_tanh: bool = True
    fit_exponent: bool = True
    shape_ratio_bounds: tuple[float, float] = (-0.95, 3.0)
    max_iterations: int = 100
    abandon_after_iterations: int | None = 30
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
        if self.abandon_after_iterations is not None and not (
            isinstance(self.abandon_after_iterations, int) and self.abandon_after_iterations >= 1
        ):
            raise ValueError("HysteresisFitSettings.abandon_after_iterations must be None or a positive integer")
        if self.warm_up_s is not None and not (math.isfinite(self.warm_up_s) and self.warm_up_s >= 0):
            raise ValueError("HysteresisFitSettings.warm_up_s must be >= 0 or None")
        if self.fit_duration_s is not None and not self.fit_duration_s > 0:
            raise ValueError("HysteresisFitSettings.fit_duration_s must be positive or None")
        lower, upper = self.shape_ratio_bounds
        if not -1.0 < lower < upper:
            raise ValueError("HysteresisFitSettings.shape_ratio_bounds must satisfy -1 < lower < upper")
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
        record = dataclasses.asdict(self)
        record["laws"] = {name: list(self.law(name)) for name in CURRENT_DEPENDENT}
        record["shape_ratio_bounds"] = list(self.shape_ratio_bounds)
        return record


# The model family ``efclab identify --model`` offers (each one HysteresisFitSettings' model fields); every
# member has every Eq. 34 term the data can carry unless its name says otherwise. Chosen by cross-validation.
MODEL_FAMILY: dict[str, dict[str, Any]] = {
    "eq34": {"laws": DEFAULT_LAWS, "thinning_degree": None},
    "eq34-thinning": {"laws": DEFAULT_LAWS, "thinning_degree": 0},
    "eq34-polynomial": {"laws": POLYNOMIAL_LAWS, "thinning_degree": None},
    "narrow-thinning": {
        "laws": DEFAULT_LAWS,
        "thinning_degree": 0,
        "fit_k0": False,
        "fit_tanh": False,
        "fit_exponent": False,
    },
}
MODEL_DESCRIPTIONS = {
    "eq34": "Eq. 34, every term (k0, k1, f tanh(kf x), n, xi/gamma); F_y quadratic, c0 exp-quadratic, c1 exp-linear",
    "eq34-thinning": "as eq34, c0 shear-thinning c0/sqrt(1 + (b v)^2), one b",
    "eq34-polynomial": "as eq34, c0 and c1 linear in current (F_y quadratic)",
    "narrow-thinning": "the law shipped before: k0 = f = 0, n = 2, shear-thinning",
}


def model_settings(model: str, base: HysteresisFitSettings | None = None) -> HysteresisFitSettings:
    """``base`` (default settings) with the model fields of the named member of :data:`MODEL_FAMILY`."""
    if model not in MODEL_FAMILY:
        raise ValueError(f"unknown model {model!r} (expected auto or one of {', '.join(MODEL_FAMILY)})")
    base = base or HysteresisFitSettings()
    defaults = HysteresisFitSettings()
    fields = {name: getattr(defaults, name) for name in ("fit_k0", "fit_tanh", "fit_exponent")}
    fields.update(MODEL_FAMILY[model])
    fields["laws"] = dict(fields["laws"])
    return dataclasses.replace(base, **fields)


@dataclass(frozen=True)
class Scales:
    """Data-based reference values of the normalisation."""

    force_N: float
    velocity_m_per_s: float
    displacement_m: float
    yield_displacement_m: float = 3.0e-4


class LawParameterisation:
    """Maps the normalised decision vector theta to the law and back, for given laws and scales.

    theta holds, for F_y, c0 and c1, the logarithms of their values at equally spaced node currents relative to
    a reference; the law passes through the nodes (in value for a polynomial law, in logarithm for an
    exponential one). Then log(z_y / 0.3 mm), r = xi/gamma, n, log b (thinning), f relative to F and
    log(kf X), k0 and k1 relative to F/X (F, X: the largest tested force and displacement).
    """

    def __init__(self, settings: HysteresisFitSettings, scales: Scales):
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
        if settings.fit_exponent:
            names.append("exponent_n")
        self.thinning_node_currents = (
            np.zeros(0) if settings.thinning_degree is None else np.linspace(0.0, 1.0, settings.thinning_degree + 1)
        )
        # b = 1/v_s relative to 1/(the largest tested velocity): b_ref v = 1 at the fastest sample
        self.thinning_reference_s_per_m = 1.0 / scales.velocity_m_per_s
        names += [f"log_c0_thinning@{i:g}A" for i in self.thinning_node_currents]
        if settings.fit_tanh:
            names += ["f_scaled", "log_kf_relative"]
        if settings.fit_k0:
            names.append("k0_scaled")
        if settings.fit_k1:
            names.append("k1_scaled")
        self.names = tuple(names)
        self.index = {name: k for k, name in enumerate(self.names)}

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
                lower.append(self.settings.shape_ratio_bounds[0])
                upper.append(self.settings.shape_ratio_bounds[1])
            elif name == "exponent_n":
                lower.append(EXPONENT_RANGE[0])
                upper.append(EXPONENT_RANGE[1])
            elif name == "f_scaled":
                lower.append(0.0)
                upper.append(2.0)
            elif name == "log_kf_relative":
                # kf X from 0.05 (tanh linear over the stroke: a spring like k1) to 400 (a friction-like step)
                lower.append(-3.0)
                upper.append(6.0)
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

    def at_bounds(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(at lower, at upper): which entries of ``theta`` lie on a bound of the fit, within
        :data:`AT_BOUND_FRACTION` of the bound's range (where IPOPT's interior point leaves them)."""
        lower, upper = self.bounds()
        margin = AT_BOUND_FRACTION * (upper - lower)
        theta = np.asarray(theta, dtype=float)
        return theta - lower < margin + 1e-8, upper - theta < margin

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
        """Named pieces of theta (works on numpy arrays and CasADi symbols); unfitted terms at their fixed value."""
        pieces: dict[str, Any] = {}
        offset = 0
        for name in CURRENT_DEPENDENT:
            count = self.settings.degree(name) + 1
            pieces[name] = theta[offset : offset + count]
            offset += count
        zero = 0.0 * theta[0]
        pieces["log_yield"] = theta[self.index["log_yield_displacement"]]
        pieces["shape_ratio"] = theta[self.index["shape_ratio"]]
        pieces["n"] = theta[self.index["exponent_n"]] if self.settings.fit_exponent else 2.0
        first = offset + 2 + int(self.settings.fit_exponent)
        pieces["log_thinning"] = theta[first : first + self.thinning_node_currents.size]
        if self.settings.fit_tanh:
            pieces["f"] = theta[self.index["f_scaled"]] * self.scales.force_N
            pieces["kf"] = self._exp(theta)(theta[self.index["log_kf_relative"]]) / self.scales.displacement_m
        else:
            pieces["f"], pieces["kf"] = zero, zero + 1.0
        for name, fitted in (("k0", self.settings.fit_k0), ("k1", self.settings.fit_k1)):
            pieces[name] = theta[self.index[f"{name}_scaled"]] * self.stiffness_reference_N_per_m if fitted else zero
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

    def _gamma(self, yield_displacement: Any, ratio: Any, exponent: Any) -> Any:
        # A = 1: z_y^n = A/(gamma + xi) = 1/(gamma (1 + r))
        return 1.0 / (yield_displacement**exponent * (1.0 + ratio))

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
        gamma = self._gamma(yield_displacement, ratio, pieces["n"])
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
            f_N=pieces["f"],
            kf_per_m=pieces["kf"],
            c0_thinning_s_per_m=thinning,
            n=pieces["n"],
        )

    def _thinning_coefficients(self, log_nodes: Any) -> list[Any]:
        """Coefficients (increasing powers) of log b through the node values of theta."""
        nodes = self.thinning_node_currents
        inverse = np.linalg.inv(np.vander(nodes, increasing=True))
        values = [log_nodes[k] + math.log(self.thinning_reference_s_per_m) for k in range(nodes.size)]
        return [_dot(inverse[k], values) for k in range(nodes.size)]

    def law(self, theta: np.ndarray) -> CurrentLaw:
        """The CurrentLaw (paper form: alpha, gamma, xi, c0, c1, k0, k1, f, kf, n) of a numeric theta."""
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
            f_N=(max(float(pieces["f"]), 0.0) + 0.0,),
            kf_per_m=(float(pieces["kf"]),),
            c0_thinning_s_per_m=thinning,
            exponential=tuple(sorted(exponential)),
            n=float(pieces["n"]),
        )

    def physical(self, theta: Any) -> tuple[list[str], list[str], Any]:
        """(names, units, values) of the reported parameters: node values, z_y, r, n, gamma, xi, b, f, kf, k0, k1."""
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
        gamma = self._gamma(yield_displacement, pieces["shape_ratio"], pieces["n"])
        names += ["yield_displacement_m", "shape_ratio_xi_over_gamma"]
        units += ["m", "1"]
        values += [yield_displacement, pieces["shape_ratio"]]
        if self.settings.fit_exponent:
            names.append("exponent_n")
            units.append("1")
            values.append(pieces["n"])
        names += ["gamma_per_m^n", "xi_per_m^n"]
        units += ["1/m^n", "1/m^n"]
        values += [gamma, pieces["shape_ratio"] * gamma]
        for k, current in enumerate(self.thinning_node_currents):
            names.append(f"c0_saturation_velocity_m_per_s(i={current:g} A)")
            units.append("m/s")
            values.append(exp(-pieces["log_thinning"][k]) / self.thinning_reference_s_per_m)
        if self.settings.fit_tanh:
            names += ["f_N", "kf_per_m"]
            units += ["N", "1/m"]
            values += [pieces["f"], pieces["kf"]]
        for name, fitted in (("k0", self.settings.fit_k0), ("k1", self.settings.fit_k1)):
            if fitted:
                names.append(f"{name}_N_per_m")
                units.append("N/m")
                values.append(pieces[name])
        return names, units, values

    def initial_guess(self, tests: Sequence[Any]) -> np.ndarray:
        """A guess from the data (prepared tests): F_y ~0.8 max|F|, c0 ~0.3 max|F|/max|v|, c1 ~4 max|F|/max|v|,
        z_y 0.3 mm, r = 0, n = 2, no thinning, f 2 % of F with kf X = e, k0 and k1 2 % of F/X."""
        # per distinct current (several series may share one): the largest force and velocity of its tests
        currents = np.unique([p.current_A for p in tests])
        force = np.array([max(np.max(np.abs(p.test.force_N)) for p in tests if p.current_A == i) for i in currents])
        velocity = np.array(
            [max(np.max(np.abs(p.velocity_m_per_s)) for p in tests if p.current_A == i) for i in currents]
        )
        guesses = {
            "yield_force_N": 0.8 * force,
            "c0_Ns_per_m": 0.3 * force / velocity,
            "c1_Ns_per_m": 4.0 * force / velocity,
        }
        theta = np.zeros(self.size)
        offset = 0
        for name in CURRENT_DEPENDENT:
            at_nodes = np.interp(self.node_currents[name], currents, guesses[name])
            theta[offset : offset + at_nodes.size] = np.log(at_nodes / self.references[name])
            offset += at_nodes.size
        initial = {"exponent_n": 2.0, "f_scaled": 0.02, "log_kf_relative": 1.0, "k0_scaled": 0.02, "k1_scaled": 0.02}
        for name, value in initial.items():
            if name in self.index:
                theta[self.index[name]] = value
        return theta


def _dot(weights: np.ndarray, vector: Any) -> Any:
    total = 0.0
    for k, weight in enumerate(weights):
        total = total + float(weight) * vector[k]
    return total
