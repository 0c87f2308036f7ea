"""Standard errors of the hysteresis fit's physical parameters from the Gauss–Newton Hessian of the
single-shooting residuals (the initial states as nuisance parameters), also corrected for the residuals'
autocorrelation, and the correlations worth a warning."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from efclab.identify.problem import PACKED_PARAMETERS, HysteresisProblem, pack, rest_state, sensitivity_function
from efclab.identify.smoothing import moving_average_matrix


def standard_errors(
    problem: HysteresisProblem, theta: np.ndarray, variables: np.ndarray | None = None
) -> tuple[list[dict[str, Any]], list[str]]:
    """Standard errors of the physical parameters from the Gauss–Newton Hessian J^T J of the weighted residuals.

    J is the sensitivity of the single-shooting residuals to theta and to each test's initial state (nuisance
    parameters, marginalised). sigma^2 = ||r||^2/(n - p). The residuals of a model fit are correlated in time;
    the corrected figure inflates the error by sqrt(n/n_eff), n_eff = n (1 - rho)/(1 + rho) with rho the
    residuals' lag-one autocorrelation. Parameters at a bound get no error (the Hessian does not describe them),
    nor those that act on no simulated force (kf once f = 0).
    """
    import casadi

    law_map = problem.law_map
    interval = problem.settings.shooting_interval
    settings = problem.settings
    theta_symbol = casadi.MX.sym("theta", law_map.size)
    directions = 2 + PACKED_PARAMETERS
    jacobians, residual_blocks = [], []
    for block in problem.blocks:
        samples = block.intervals * interval
        motion = block.motion(interval)
        x = motion[0]
        # one chain over the whole test with its sensitivities to (initial state, packed parameters)
        chain = sensitivity_function(
            settings.substeps, problem.sample_time_s, settings.compiled, settings.fit_exponent
        ).mapaccum("test_sensitivity", samples, 2)
        packed = pack(law_map.parameters_at(theta_symbol, block.prepared.current_A))
        packed_function = casadi.Function("packed", [theta_symbol], [packed, casadi.jacobian(packed, theta_symbol)])
        packed_value, packed_by_theta = (np.asarray(value, dtype=float) for value in packed_function(theta))
        # the state the multiple-shooting solution holds at the test's first node (rest if not given)
        if variables is not None:
            start_state = variables[block.node_offset : block.node_offset + 2]
        else:
            start_state = rest_state(x[0])
        _, _, forces, force_rows = chain(
            start_state, np.eye(2, directions), motion, np.tile(packed_value, (1, samples))
        )
        simulated = np.asarray(forces, dtype=float).ravel()
        sensitivity = np.asarray(force_rows, dtype=float).reshape(samples, directions)
        matrix = moving_average_matrix(block.scored_rows, block.prepared.moving_average_samples, samples)
        measured = block.prepared.test.force_N[block.start + 1 + block.scored_rows]
        residual_blocks.append(block.weight * (matrix @ simulated - measured))
        by_theta = block.weight * (matrix @ (sensitivity[:, 2:] @ packed_by_theta))
        by_initial = block.weight * (matrix @ sensitivity[:, :2])
        jacobians.append(np.hstack([by_theta, by_initial]))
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
    at_lower, at_upper = law_map.at_bounds(theta)
    at_bound = at_lower | at_upper
    # a parameter that acts on no simulated force (kf once f = 0) is not determined by the data at all
    column_norms = np.linalg.norm(full[:, :count], axis=0)
    inactive = (column_norms <= 1e-12 * column_norms.max()) & ~at_bound
    free = np.concatenate([~(at_bound | inactive), np.ones(2 * len(problem.blocks), dtype=bool)])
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
        elif np.any(inactive[uses]):
            error, note = None, "acts on no simulated force (e.g. kf with f = 0): not determined"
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
    with np.errstate(invalid="ignore", divide="ignore"):  # NaN for parameters at a bound
        standard = np.sqrt(np.diag(covariance_theta))
        correlation = covariance_theta / np.outer(standard, standard)
    for a in range(count):
        for b in range(a + 1, count):
            if np.isfinite(correlation[a, b]) and abs(correlation[a, b]) > 0.98:
                warnings.append(f"{law_map.names[a]} and {law_map.names[b]} correlated {correlation[a, b]:+.3f}")
    return reported, warnings
