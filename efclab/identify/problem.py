"""The hysteresis fit's NLP: multiple shooting over prepared tests, built once, solved from many starts (CasADi +
IPOPT).

- decision variables, all of order one: the law's parameters in normalised coordinates
  (:class:`~efclab.identify.parameterisation.LawParameterisation`) and the states (z/z_y, y/10 mm) at a
  shooting node every ``shooting_interval`` samples of every test;
- one compiled CasADi function advances one sample (RK4 of :func:`efclab.models.damper.mr_damper.rk4_over_sample`,
  ``substeps`` per sample, motion interpolated linearly within the sample; generated to C with its Jacobian and
  cached); chained over each interval, continuity constraints join the intervals;
- the measurement model: the force simulated on the test's *unsmoothed* motion is passed through the source's
  moving average when the test says it was smoothed (:mod:`efclab.identify.scoring`);
- objective: sum over tests of ||F_model - F_measured||^2 / ||F_measured - mean||^2 after the warm-up, so that
  every test weighs the same in fit-% terms; Gauss–Newton Hessian 2 JᵀJ, gradient 2 Jᵀr and the constraints'
  Jacobian from one evaluation of compiled forward-sensitivity chains per iterate; a start stops on IPOPT's
  iteration limit or tolerances, or is abandoned when still above the data-based start point's objective after
  ``abandon_after_iterations`` (never on wall time: the result must not depend on the machine's load).
"""

from __future__ import annotations

import functools
import logging
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi
import numpy as np

from efclab.backend import CASADI
from efclab.errors import InputError
from efclab.identify.parameterisation import HysteresisFitSettings, LawParameterisation, Scales
from efclab.identify.scoring import PreparedTest
from efclab.identify.smoothing import moving_average_matrix
from efclab.models.damper.mr_damper import HysteresisParameters, hysteresis_force, hysteresis_rates, rk4_over_sample

LOGGER = logging.getLogger(__name__)

# Damping on the y nodes and on theta in the Gauss-Newton Hessian (see HysteresisProblem), relative to the
# objective: it regularises directions the residuals do not see (y with k0 = 0, kf with f = 0) and moves no
# optimum (the objective is unchanged).
NODE_DAMPING = 1e-7
THETA_DAMPING = 1e-9
# How far the objective may rise (relative) when bound-active parameters are put on their bounds (rounding, and
# the barrier's last mu; on the shipped fit the objective fell by 4e-10, relative)
BOUND_OBJECTIVE_RISE = 1e-6
# The node states are (z / z_y, y / Y): z relative to the yield displacement z_y = 1/sqrt(gamma + xi) of the
# parameters at hand (so |z/z_y| <= 1 on the hysteresis, whatever theta), y relative to a fixed Y = 10 mm.
# Fixed numbers, so that the compiled sample function does not depend on the data.
INTERNAL_DISPLACEMENT_SCALE_M = 1.0e-2
_PLACEHOLDER = "efclab_compiled_function"  # codegen.PLACEHOLDER_NAME: compile_external renames it and its jac_


# alpha, gamma, xi, c0, c1, k0, k1, f, kf, c0_thinning, n
PACKED_PARAMETERS = 11


def _sample_function(substeps: int, sample_time_s: float, free_exponent: bool):
    """casadi.Function (scaled state, [x0, x1, v0, v1], parameters [11]) -> (scaled next state, force there).

    RK4 with ``substeps`` steps per sample, the motion interpolated linearly within the sample. With
    ``free_exponent`` the exponent n is the last parameter (|z| smoothed); else n = 2 exactly (z|z|).
    """
    state_scaled = casadi.SX.sym("state", 2)
    motion = casadi.SX.sym("motion", 4)
    packed = casadi.SX.sym("parameters", PACKED_PARAMETERS)
    exponent = packed[10] if free_exponent else 2.0
    p = HysteresisParameters(*(packed[k] for k in range(10)), n=exponent)
    yield_displacement = (p.gamma_per_m2 + p.xi_per_m2) ** (-1.0 / exponent)
    scale = casadi.vertcat(yield_displacement, INTERNAL_DISPLACEMENT_SCALE_M)
    x0, x1, v0, v1 = (motion[j] for j in range(4))

    def rate(s, fraction):
        x, v = x0 + (x1 - x0) * fraction, v0 + (v1 - v0) * fraction
        return casadi.vertcat(*hysteresis_rates(CASADI, s[0], s[1], x, v, p))

    s = rk4_over_sample(rate, state_scaled * scale, sample_time_s, substeps)
    force = hysteresis_force(CASADI, s[0], s[1], x1, v1, p)
    return casadi.Function(_PLACEHOLDER, [state_scaled, motion, packed], [s / scale, force])


@functools.lru_cache(maxsize=8)
def sample_function(substeps: int, sample_time_s: float, compiled: bool = True, free_exponent: bool = False):
    """The sample function, compiled to native code together with its Jacobian (cached on disk by a hash of
    the code), so that CasADi's derivatives of its chains cost one compiled Jacobian per sample. Falls back to
    CasADi's virtual machine (several times slower) when no C compiler works."""

    function = _sample_function(substeps, sample_time_s, free_exponent)
    if not compiled:
        return function
    from efclab.codegen import CompilerSettings, compile_external

    # -O2: the sample function is small and compiled once per (substeps, sample time); -O3 buys nothing here.
    external = compile_external([function, function.jacobian()], CompilerSettings(flags=("-O2",)), "efclab_identify")
    if external is None:
        LOGGER.warning("compiling the Bouc-Wen sample function failed, using CasADi's virtual machine")
        return function
    return external


def _sensitivity_function(substeps: int, sample_time_s: float, free_exponent: bool):
    """casadi.Function (s, S, motion, parameters) -> (s next, S next, force there, its sensitivity).

    The sample function with its forward sensitivities carried along: S (2 x 13) is d s / d (s0, parameters)
    of the shooting interval's start state s0 and the 11 packed parameters; S next = (d s'/d s) S + (0, d s'/d p)
    and the force's row likewise. Chained over an interval (mapaccum), it gives the interval's Jacobian in one
    pass, with one Jacobian of the sample per sample (CasADi's own derivative of the chain took one per
    direction).
    """
    base = _sample_function(substeps, sample_time_s, free_exponent)
    state = casadi.SX.sym("state", 2)
    sensitivity = casadi.SX.sym("sensitivity", 2, 2 + PACKED_PARAMETERS)
    motion = casadi.SX.sym("motion", 4)
    packed = casadi.SX.sym("parameters", PACKED_PARAMETERS)
    next_state, force = base(state, motion, packed)
    outputs = casadi.vertcat(next_state, force)
    carried = casadi.mtimes(casadi.jacobian(outputs, state), sensitivity) + casadi.horzcat(
        casadi.SX(3, 2), casadi.jacobian(outputs, packed)
    )
    return casadi.Function(
        _PLACEHOLDER,
        [state, sensitivity, motion, packed],
        [next_state, carried[:2, :], force, carried[2, :]],
    )


@functools.lru_cache(maxsize=8)
def sensitivity_function(substeps: int, sample_time_s: float, compiled: bool = True, free_exponent: bool = False):
    """The sensitivity sample function, compiled (cached on disk); CasADi's virtual machine without a compiler."""
    function = _sensitivity_function(substeps, sample_time_s, free_exponent)
    if not compiled:
        return function
    from efclab.codegen import CompilerSettings, compile_external

    external = compile_external([function], CompilerSettings(flags=("-O2",)), "efclab_identify_sensitivity")
    if external is None:
        LOGGER.warning("compiling the Bouc-Wen sensitivity function failed, using CasADi's virtual machine")
        return function
    return external


def rest_state(displacement_m: float) -> np.ndarray:
    return np.array([0.0, displacement_m / INTERNAL_DISPLACEMENT_SCALE_M])


def pack(p: HysteresisParameters):
    return casadi.vertcat(
        p.alpha_N_per_m,
        p.gamma_per_m2,
        p.xi_per_m2,
        p.c0_Ns_per_m,
        p.c1_Ns_per_m,
        p.k0_N_per_m,
        p.k1_N_per_m,
        p.f_N,
        p.kf_per_m,
        p.c0_thinning_s_per_m,
        p.n,
    )


@dataclass
class TestBlock:
    prepared: PreparedTest
    start: int  # first simulated sample
    intervals: int
    node_offset: int  # offset of the node states in the decision vector
    scored_rows: np.ndarray  # indices (relative to start) of the scored samples
    weight: float  # 1/||F_scored - mean||

    def motion(self, interval: int) -> np.ndarray:
        """[x0, x1, v0, v1] of every simulated sample (4 x intervals * interval): the sample function's motion."""
        end = self.start + self.intervals * interval + 1
        x = self.prepared.displacement_m[self.start : end]
        v = self.prepared.velocity_m_per_s[self.start : end]
        return np.vstack([x[:-1], x[1:], v[:-1], v[1:]])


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


class _Callback(casadi.Callback):
    """One derivative of :class:`_GaussNewtonCallbacks` for IPOPT (``scaled``: times the objective weight)."""

    def __init__(self, name, cache, inputs, outputs, scaled):
        casadi.Callback.__init__(self)
        self.cache, self.inputs, self.outputs, self.scaled = cache, inputs, outputs, scaled
        self.construct(name, {})

    def get_n_in(self):
        return len(self.inputs)

    def get_n_out(self):
        return len(self.outputs)

    def get_name_in(self, i):
        return self.inputs[i][0]

    def get_name_out(self, i):
        return self.outputs[i][0]

    def get_sparsity_in(self, i):
        return self.inputs[i][1]

    def get_sparsity_out(self, i):
        return self.cache.sparsity(self.outputs[i][1])

    def eval(self, arguments):
        values = self.cache.at(arguments[0])
        results = [values[index] for _, index in self.outputs]
        return [arguments[2] * r for r in results] if self.scaled else results


# IPOPT's status of a start stopped by HysteresisFitSettings.abandon_after_iterations
ABANDONED_STATUS = "Abandoned_Above_Data_Based_Start"


class _AbandonWatch(casadi.Callback):
    """IPOPT's iteration callback: stops the start if its objective at iteration ``iterations`` is above ``bar``
    (a number of the problem, not of time or of other starts: the same start ends the same way anywhere)."""

    def __init__(self, variables: int, constraints: int, iterations: int):
        casadi.Callback.__init__(self)
        self.sizes = {"x": variables, "f": 1, "g": constraints, "lam_x": variables, "lam_g": constraints, "lam_p": 0}
        self.iterations = iterations
        self.bar = math.inf
        self.calls = 0
        self.abandoned = False
        self.construct("efclab_abandon_watch", {})

    def reset(self, bar: float) -> None:
        self.bar, self.calls, self.abandoned = bar, 0, False

    def get_n_in(self):
        return casadi.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return casadi.nlpsol_out(i)

    def get_name_out(self, i):
        return "stop"

    def get_sparsity_in(self, i):
        return casadi.Sparsity.dense(self.sizes[casadi.nlpsol_out(i)], 1)

    def eval(self, arguments):
        iteration, self.calls = self.calls, self.calls + 1  # IPOPT calls it once per iteration, from iteration 0
        if iteration == self.iterations and float(arguments[1]) > self.bar:
            self.abandoned = True
            return [1]
        return [0]


class _GaussNewtonCallbacks:
    """IPOPT's gradient, constraint Jacobian and Hessian sharing one evaluation of ``derivatives (w) -> (f,
    grad f, g, J_g, triu H)`` per point (cached on the point's bytes: IPOPT asks for the three at the same point
    one after the other, and each would run the sensitivity chains again)."""

    def __init__(self, derivatives: Any):
        self._derivatives = derivatives
        self._key: bytes | None = None
        self._values: list[Any] = []
        x = derivatives.sparsity_in(0)
        scalar, empty = casadi.Sparsity.dense(1, 1), casadi.Sparsity.dense(0, 1)
        multipliers = casadi.Sparsity.dense(derivatives.size1_out(2), 1)
        self.gradient = _Callback("efclab_gradient", self, [("x", x), ("p", empty)], [("f", 0), ("grad_f_x", 1)], False)
        self.constraint_jacobian = _Callback(
            "efclab_constraint_jacobian", self, [("x", x), ("p", empty)], [("g", 2), ("jac_g_x", 3)], False
        )
        self.hessian = _Callback(
            "efclab_hessian",
            self,
            [("x", x), ("p", empty), ("lam_f", scalar), ("lam_g", multipliers)],
            [("triu_hess_gamma_x_x", 4)],
            True,
        )

    def sparsity(self, output: int) -> Any:
        return self._derivatives.sparsity_out(output)

    def at(self, point: Any) -> list[Any]:
        key = np.asarray(point, dtype=float).tobytes()
        if key != self._key:
            self._values = list(self._derivatives(point))
            self._key = key
        return self._values


class HysteresisProblem:
    """The multiple-shooting NLP over a set of prepared sine tests, built once, solved from many starts."""

    def __init__(self, tests: Sequence[PreparedTest], settings: HysteresisFitSettings):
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
        scales = Scales(
            force_N=max(float(np.max(np.abs(p.test.force_N))) for p in tests),
            velocity_m_per_s=max(float(np.max(np.abs(p.velocity_m_per_s))) for p in tests),
            displacement_m=max(float(np.max(np.abs(p.displacement_m))) for p in tests),
        )
        self.scales = scales
        self.law_map = LawParameterisation(settings, scales)
        self.sample_function = sample_function(
            settings.substeps, self.sample_time_s, settings.compiled, settings.fit_exponent
        )
        interval = settings.shooting_interval
        offset = self.law_map.size
        self.blocks: list[TestBlock] = []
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
            # forces at samples start+1 .. end-1 are simulated; the scored ones after the warm-up and the
            # moving average's first window
            relative_rows = np.arange(prepared.first_scored, end) - (start + 1)
            relative_rows = relative_rows[relative_rows >= prepared.moving_average_samples - 1]
            measured = prepared.test.force_N[start + 1 + relative_rows]
            weight = 1.0 / float(np.linalg.norm(measured - measured.mean()))
            self.blocks.append(TestBlock(prepared, start, intervals, offset, relative_rows, weight))
            offset += 2 * (intervals + 1)
        self.variable_count = offset

    @functools.cached_property
    def _nlp(self) -> dict[str, Any]:
        """The IPOPT solver, its bounds and the residual function; built on the first solve (a process that
        only draws starts or computes standard errors never pays for it)."""
        settings, interval = self.settings, self.settings.shooting_interval
        chain = self.sample_function.mapaccum(interval)
        theta = casadi.MX.sym("theta", self.law_map.size)
        variables = [theta]
        lower_theta, upper_theta = self.law_map.bounds()
        lower, upper = [lower_theta], [upper_theta]
        constraints, residuals = [], []
        # the Jacobian of the constraints, assembled from the sensitivity chains (see _sensitivity_function)
        sensitivity_chain = sensitivity_function(
            settings.substeps, self.sample_time_s, settings.compiled, settings.fit_exponent
        ).mapaccum("sensitivity_chain", interval, 2)
        directions = 2 + PACKED_PARAMETERS
        initial_sensitivity = casadi.DM(np.eye(2, directions))
        # g again from the sensitivity chains (the Jacobian's function returns both), and the Jacobian's blocks
        sensitive_continuity, sensitive_residuals = [], []
        jacobian_continuity, residual_by_theta, residual_by_nodes = [], [], []
        for index, block in enumerate(self.blocks):
            prepared, start, intervals = block.prepared, block.start, block.intervals
            motion = block.motion(interval)
            nodes = casadi.MX.sym(f"nodes_{index}", 2, intervals + 1)
            variables.append(casadi.vec(nodes))
            # z/z_y stays within +-1 on the hysteresis; y/Y within the stroke (plus the drift allowed by k0 = 0)
            lower.append(np.tile([-1.5, -20.0], intervals + 1))
            upper.append(np.tile([1.5, 20.0], intervals + 1))
            packed = pack(self.law_map.parameters_at(theta, prepared.current_A))
            packed_by_theta = casadi.jacobian(packed, theta)
            end_states, forces = [], []
            sensitive_ends, sensitive_forces, end_by_node, end_by_packed, force_by_node, force_by_packed = (
                [],
                [],
                [],
                [],
                [],
                [],
            )
            for m in range(intervals):
                motion_m = motion[:, m * interval : (m + 1) * interval]
                parameters_m = casadi.repmat(packed, 1, interval)
                states_m, forces_m = chain(nodes[:, m], motion_m, parameters_m)
                end_states.append(states_m[:, -1])
                forces.append(forces_m)
                states_m, carried, forces_m, force_rows = sensitivity_chain(
                    nodes[:, m], initial_sensitivity, motion_m, parameters_m
                )
                sensitive_ends.append(states_m[:, -1])
                sensitive_forces.append(forces_m)
                end_sensitivity = carried[:, -directions:]
                end_by_node.append(end_sensitivity[:, :2])
                end_by_packed.append(end_sensitivity[:, 2:])
                force_sensitivity = casadi.reshape(force_rows, directions, interval).T
                force_by_node.append(force_sensitivity[:, :2])
                force_by_packed.append(force_sensitivity[:, 2:])
            constraints.append(casadi.vec(casadi.horzcat(*end_states) - nodes[:, 1:]))
            sensitive_continuity.append(casadi.vec(casadi.horzcat(*sensitive_ends) - nodes[:, 1:]))
            simulated = casadi.reshape(casadi.horzcat(*forces), intervals * interval, 1)
            measured = prepared.test.force_N[start + 1 + block.scored_rows]
            matrix = casadi.DM(
                moving_average_matrix(block.scored_rows, prepared.moving_average_samples, intervals * interval).tocsc()
            )
            residuals.append(block.weight * (casadi.mtimes(matrix, simulated) - measured))
            # continuity rows of interval m: d/d node m = S_end[:, :2], d/d node m+1 = -I, d/d theta via packed
            rows = 2 * intervals
            by_nodes = casadi.horzcat(casadi.diagcat(*end_by_node), casadi.MX(rows, 2)) - casadi.horzcat(
                casadi.MX(rows, 2), casadi.MX.eye(rows)
            )
            jacobian_continuity.append((casadi.mtimes(casadi.vertcat(*end_by_packed), packed_by_theta), by_nodes))
            residual_by_theta.append(
                casadi.mtimes(block.weight * casadi.mtimes(matrix, casadi.vertcat(*force_by_packed)), packed_by_theta)
            )
            residual_by_nodes.append(
                block.weight
                * casadi.mtimes(
                    matrix, casadi.horzcat(casadi.diagcat(*force_by_node), casadi.MX(intervals * interval, 2))
                )
            )
            sensitive_simulated = casadi.reshape(casadi.horzcat(*sensitive_forces), intervals * interval, 1)
            sensitive_residuals.append(block.weight * (casadi.mtimes(matrix, sensitive_simulated) - measured))
        # Gauss-Newton: the objective's Hessian 2 J^T J (the residuals' and the constraints' curvature left
        # out), its gradient 2 J^T r and the constraints' Jacobian from the sensitivity chains; the line
        # search's trial points evaluate only the plain chains (f, g).
        residual = casadi.vertcat(*residuals)
        w = casadi.vertcat(*variables)
        node_columns = [2 * (block.intervals + 1) for block in self.blocks]
        total_nodes = sum(node_columns)
        jacobian_rows, before = [], 0
        for (by_theta, by_nodes), count in zip(jacobian_continuity, node_columns, strict=True):
            rows = by_theta.shape[0]
            jacobian_rows.append(
                casadi.horzcat(
                    by_theta, casadi.MX(rows, before), by_nodes, casadi.MX(rows, total_nodes - before - count)
                )
            )
            before += count
        sensitive_constraints = list(sensitive_continuity)
        continuity_count = int(sum(c.shape[0] for c in constraints))
        if settings.monotone:
            slopes = self.law_map.slopes(theta)
            constraints.append(slopes)
            sensitive_constraints.append(slopes)
            jacobian_rows.append(
                casadi.horzcat(casadi.jacobian(slopes, theta), casadi.MX(slopes.shape[0], total_nodes))
            )
        lower_constraints = np.zeros(int(sum(c.shape[0] for c in constraints)))
        upper_constraints = np.zeros_like(lower_constraints)
        upper_constraints[continuity_count:] = np.inf
        sensitive_residual = casadi.vertcat(*sensitive_residuals)
        residual_jacobian = casadi.horzcat(casadi.vertcat(*residual_by_theta), casadi.diagcat(*residual_by_nodes))
        # With k0 = 0 the internal displacement y does not act on the force: a common shift of a test's y nodes
        # is then free. A tiny damping on those nodes (and on theta) keeps the Hessian regular without moving the
        # optimum (the objective is unchanged).
        damping = np.zeros(self.variable_count)
        damping[: self.law_map.size] = THETA_DAMPING
        for block in self.blocks:
            damping[block.node_offset + 1 : block.node_offset + 2 * (block.intervals + 1) : 2] = NODE_DAMPING
        derivatives = casadi.Function(
            "gauss_newton_derivatives",
            [w],
            [
                casadi.sumsqr(sensitive_residual),
                # dense: CasADi's IPOPT interface copies the gradient and g as dense vectors
                casadi.densify(2.0 * casadi.mtimes(residual_jacobian.T, sensitive_residual)),
                casadi.densify(casadi.vertcat(*sensitive_constraints)),
                casadi.vertcat(*jacobian_rows),
                casadi.triu(
                    2.0 * (casadi.mtimes(residual_jacobian.T, residual_jacobian) + casadi.diag(casadi.DM(damping)))
                ),
            ],
        )
        callbacks = _GaussNewtonCallbacks(derivatives)
        nlp = {"x": w, "f": casadi.sumsqr(residual), "g": casadi.vertcat(*constraints)}
        print_level = int(os.environ.get("EFCLAB_IPOPT_PRINT_LEVEL", "0"))  # IPOPT's own log, for profiling
        options = {
            "grad_f": callbacks.gradient,
            "jac_g": callbacks.constraint_jacobian,
            "hess_lag": callbacks.hessian,
            "show_eval_warnings": False,
            "ipopt.print_level": print_level,
            "ipopt.print_timing_statistics": "yes" if print_level else "no",
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.max_iter": settings.max_iterations,
            "ipopt.tol": 1e-8,
            "ipopt.acceptable_tol": 1e-4,
            "ipopt.acceptable_iter": 3,
            "ipopt.acceptable_obj_change_tol": 1e-6,
            "ipopt.mu_strategy": "adaptive",
        }
        watch = None
        if settings.abandon_after_iterations is not None:
            watch = _AbandonWatch(self.variable_count, lower_constraints.size, settings.abandon_after_iterations)
            options["iteration_callback"] = watch
        # IPOPT's linear solver runs on CasADi's OpenBLAS, loaded with the plugin: one thread here as in a capped
        # worker (efclab.parallel), so a start gives the same bytes wherever it runs (the KKT systems are small)
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        return {
            "solver": casadi.nlpsol("bouc_wen_fit", "ipopt", nlp, options),
            "callbacks": callbacks,  # the solver holds them by reference only
            "watch": watch,
            "residuals": casadi.Function("weighted_residuals", [w], [residual]),
            "lower": np.concatenate(lower),
            "upper": np.concatenate(upper),
            "lower_constraints": lower_constraints,
            "upper_constraints": upper_constraints,
        }

    @property
    def solver(self) -> Any:
        return self._nlp["solver"]

    def initial_variables(self, theta: np.ndarray) -> np.ndarray:
        """Decision vector for theta with the node states from a simulation from rest (feasible start)."""
        w = np.zeros(self.variable_count)
        w[: theta.size] = theta
        for block in self.blocks:
            states = self._simulate_nodes(theta, block)
            w[block.node_offset : block.node_offset + states.size] = states.T.ravel()
        return w

    def _simulate_nodes(self, theta: np.ndarray, block: TestBlock) -> np.ndarray:
        interval = self.settings.shooting_interval
        prepared = block.prepared
        packed = np.asarray(pack(self.law_map.parameters_at(theta, prepared.current_A)), dtype=float).ravel()
        samples = block.intervals * interval
        motion = block.motion(interval)
        x = np.append(motion[0], motion[1, -1])  # the displacement at every sample, the last included
        chain = self.sample_function.mapaccum(samples)
        states, _ = chain(rest_state(x[0]), motion, np.tile(packed[:, None], (1, samples)))
        states = np.column_stack([rest_state(x[0]), np.asarray(states, dtype=float)])[:, ::interval]
        if not np.all(np.isfinite(states)):
            states = np.column_stack([rest_state(x[m * interval]) for m in range(block.intervals + 1)])
        return states

    def _on_bounds(self, theta: np.ndarray, variables: np.ndarray, objective: float):
        """(theta, variables, objective) with the parameters IPOPT left next to a bound put on it.

        The interior point ends a bound-active parameter a distance ~mu/z off its bound (the shipped fit: n =
        1 + 3.7e-8 on n >= 1, the friction force f = 6e-4 N on f >= 0); the optimum is on the bound. Kept only
        if the objective does not rise by more than :data:`BOUND_OBJECTIVE_RISE` (relative). On the bound, the
        simulators also drop what it switches off (|z|^(n-1) at n = 1, f tanh(kf x) at f = 0).
        """
        at_lower, at_upper = self.law_map.at_bounds(theta)
        if not np.any(at_lower | at_upper):
            return theta, variables, objective
        lower, upper = self.law_map.bounds()
        snapped = np.where(at_lower, lower, np.where(at_upper, upper, theta))
        snapped_variables = variables.copy()
        snapped_variables[: snapped.size] = snapped
        snapped_objective = float(casadi.sumsqr(self._nlp["residuals"](snapped_variables)))
        if not snapped_objective <= objective * (1.0 + BOUND_OBJECTIVE_RISE):
            LOGGER.info(
                "bound-active parameters left off their bounds: the objective would rise to %.6g", snapped_objective
            )
            return theta, variables, objective
        names = [name for name, on in zip(self.law_map.names, at_lower | at_upper, strict=True) if on]
        LOGGER.info("on their bounds: %s (objective %.10g -> %.10g)", ", ".join(names), objective, snapped_objective)
        return snapped, snapped_variables, snapped_objective

    def _inside_bounds(self, theta: np.ndarray) -> np.ndarray:
        lower, upper = self.law_map.bounds()
        return np.clip(theta, lower + 1e-6, upper - 1e-6)

    @functools.cached_property
    def guess_objective(self) -> float:
        """The objective at the data-based start point (start 0 before its first iteration): the bar of
        ``HysteresisFitSettings.abandon_after_iterations``."""
        theta = self._inside_bounds(self.law_map.initial_guess(self.tests))
        return float(casadi.sumsqr(self._nlp["residuals"](self.initial_variables(theta))))

    def solve(self, theta_initial: np.ndarray, start_index: int) -> StartResult:
        """Start ``start_index`` from ``theta_initial`` (0: the data-based start, never abandoned)."""
        began = time.perf_counter()
        lower, upper = self._nlp["lower"], self._nlp["upper"]
        theta_initial = self._inside_bounds(theta_initial)
        watch = self._nlp["watch"]
        try:
            if watch is not None:
                watch.reset(self.guess_objective if start_index > 0 else math.inf)
            w0 = self.initial_variables(theta_initial)
            solution = self.solver(
                x0=w0, lbx=lower, ubx=upper, lbg=self._nlp["lower_constraints"], ubg=self._nlp["upper_constraints"]
            )
            stats = self.solver.stats()
            theta = np.asarray(solution["x"], dtype=float).ravel()[: self.law_map.size]
            objective = float(solution["f"])
            status = str(stats.get("return_status", "unknown"))
            success = bool(stats.get("success", False)) or status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
            if watch is not None and watch.abandoned:
                status, success = ABANDONED_STATUS, False
            iterations = int(stats.get("iter_count", -1))
            variables = np.asarray(solution["x"], dtype=float).ravel()
            theta, variables, objective = self._on_bounds(theta, variables, objective)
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
