"""The plain NumPy/SciPy reference simulator of the same closed loop: a per-step Python loop.

Written separately from the symbolic step of :mod:`efclab.simulate.closed_loop` (its own dynamics, delay
buffers and integrators) and evaluated with the ``NUMPY`` operations, so that the two can check each other:
tests compare them, benchmarks time them. Slow (about a millisecond per control step) by design: clarity first.

Integrators: ``"rk4"`` (the same fixed-step RK4 as the compiled step) or ``"solve_ivp"`` (SciPy's adaptive
DOP853 over each control step, commands held; an independent check of the integration error).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence

import numpy as np

from efclab.backend import NUMPY, rk4_steps
from efclab.errors import InputError, SimulationDivergedError
from efclab.models.damper.base import Demand, Measurement
from efclab.simulate.closed_loop import MEASUREMENT_CHANNELS, ClosedLoop, _with_parameters, simulation_result
from efclab.simulate.result import SimulationResult


def _scalar(value) -> float:
    return float(np.asarray(value, dtype=float).reshape(-1)[0])


def _vector(value) -> np.ndarray:
    return np.asarray(value, dtype=float).reshape(-1)


def simulate_reference(
    loop: ClosedLoop,
    track_inputs: np.ndarray,
    noise: np.ndarray | None = None,
    parameters: Mapping[str, float] | Sequence[Mapping[str, float]] | None = None,
    initial_state: np.ndarray | None = None,
    integrator: str = "rk4",
    relative_tolerance: float = 1e-10,
    absolute_tolerance: float = 1e-13,
) -> SimulationResult:
    """Simulate ``loop`` step by step in NumPy; same inputs and result layout as the compiled simulator.

    Parameters
    ----------
    loop : the closed loop (its settings give control step and RK4 substeps)
    track_inputs : (steps + 1) x m track input samples on the control grid, m
    noise : optional steps x dampers x 4 measurement noise
    parameters : strategy parameter values, as for the compiled simulator
    initial_state : closed-loop state at t = 0 (default: at rest)
    integrator : ``"rk4"`` or ``"solve_ivp"``
    relative_tolerance, absolute_tolerance : for ``"solve_ivp"``
    """
    if integrator not in ("rk4", "solve_ivp"):
        raise InputError(f"unknown integrator {integrator!r}; use 'rk4' or 'solve_ivp'")
    vehicle = loop.vehicle
    n = vehicle.size
    dt = loop.settings.control_step_s
    track = np.asarray(track_inputs, dtype=float)
    loop.input_rows(track, noise)  # the same validation as the compiled simulator
    steps = track.shape[0] - 1
    count = vehicle.damper_count
    noise_values = np.zeros((steps, count, len(MEASUREMENT_CHANNELS))) if noise is None else np.asarray(noise, float)

    parameter_vector = loop.parameter_vector(parameters)
    strategies = []
    offset = 0
    for strategy, defaults in zip(loop.strategies, loop.default_parameters, strict=True):
        values = dict(zip(defaults, parameter_vector[offset : offset + len(defaults)], strict=True))
        offset += len(defaults)
        strategies.append(_with_parameters(strategy, {k: float(v) for k, v in values.items()}))

    state0 = loop.initial_state() if initial_state is None else np.asarray(initial_state, dtype=float).copy()
    mass_inverse = np.linalg.inv(vehicle.mass)
    deflection_rows = np.asarray(vehicle.damper_deflection, dtype=float)
    mount_rows = np.asarray(vehicle.carbody_mount, dtype=float)
    damper_sizes = [damper.state_size for damper in loop.dampers]
    damper_starts = np.cumsum([2 * n, *damper_sizes])

    # Unpack the initial state into plain Python structures.
    x = state0[: loop.continuous_size].copy()
    strategy_states = [state0[s.start : s.stop].copy() for s in loop.slices["strategy"]]
    sensing_states = [state0[s.start : s.stop].copy() for s in loop.slices["sensing"]]
    buffers = [deque(state0[s.start : s.stop].tolist()) for s in loop.slices["buffer"]]
    previous = [float(state0[s.start]) for s in loop.slices["previous"]]

    def dynamics(x_now, track_now, track_rate, commands):
        q, dq = x_now[:n], x_now[n : 2 * n]
        forces = np.empty(count)
        damper_rates = []
        for j, damper in enumerate(loop.dampers):
            damper_state = x_now[damper_starts[j] : damper_starts[j + 1]]
            deflection = float(deflection_rows[j] @ q)
            rate = float(deflection_rows[j] @ dq)
            forces[j] = _scalar(damper.force(NUMPY, damper_state, deflection, rate, commands[j]))
            damper_rates.append(_vector(damper.derivative(NUMPY, damper_state, deflection, rate, commands[j])))
        acceleration = mass_inverse @ (
            -vehicle.stiffness @ q
            - vehicle.damping @ dq
            + vehicle.track_stiffness @ track_now
            + vehicle.track_damping @ track_rate
            - deflection_rows.T @ forces
        )
        return np.concatenate([dq, acceleration, *damper_rates]), acceleration, forces

    def state_vector() -> np.ndarray:
        parts = [x, *strategy_states, *sensing_states, *[np.asarray(b, dtype=float) for b in buffers], previous]
        return np.concatenate([np.asarray(part, dtype=float).reshape(-1) for part in parts])

    states = np.empty((steps, loop.state_size))
    outputs = np.empty((steps, len(loop.output_names)))
    for k in range(steps):
        states[k] = state_vector()
        track_start, track_end = track[k], track[k + 1]
        track_rate = (track_end - track_start) / dt
        _, acceleration, forces = dynamics(x, track_start, track_rate, previous)
        q, dq = x[:n], x[n : 2 * n]
        record: dict[str, float] = {
            name: acceleration[i] for i, name in enumerate(loop.output_names[:n])
        }  # coordinate accelerations come first
        applied_commands = []
        for j, damper in enumerate(loop.dampers):
            strategy = strategies[j]
            true = Measurement(
                carbody_acceleration=float(mount_rows[j] @ acceleration),
                carbody_velocity=float(mount_rows[j] @ dq),
                deflection=float(deflection_rows[j] @ q),
                deflection_rate=float(deflection_rows[j] @ dq),
            )
            chain = loop.sensing[j]
            if chain is None:
                measured = Measurement(
                    true.carbody_acceleration + noise_values[k, j, 0],
                    true.carbody_velocity + noise_values[k, j, 1],
                    true.deflection + noise_values[k, j, 2],
                    true.deflection_rate + noise_values[k, j, 3],
                )
            else:
                new_state, measured = chain.step(NUMPY, sensing_states[j], true, noise_values[k, j])
                sensing_states[j] = _vector(new_state)
            result = strategy.step(NUMPY, strategy_states[j], measured)
            strategy_states[j] = _vector(result.state) if strategy.state_size else np.zeros(0)
            command = _scalar(damper.command_for(NUMPY, strategy.demand, result.value, measured))
            if buffers[j]:
                buffers[j].append(command)
                applied = buffers[j].popleft()
            else:
                applied = command
            applied_commands.append(applied)
            label = f"damper_{j + 1}"
            demand_name = "desired_force_N" if strategy.demand is Demand.FORCE else "level"
            record.update(
                {
                    f"carbody_mount_{j + 1}_displacement_m": float(mount_rows[j] @ q),
                    f"carbody_mount_{j + 1}_velocity_m_per_s": float(mount_rows[j] @ dq),
                    f"carbody_mount_{j + 1}_acceleration_m_per_s2": float(mount_rows[j] @ acceleration),
                    f"{label}_deflection_m": float(deflection_rows[j] @ q),
                    f"{label}_deflection_rate_m_per_s": float(deflection_rows[j] @ dq),
                    f"{label}_force_N": forces[j],
                    f"{label}_command_{damper.command_name}": command,
                    f"{label}_applied_{damper.command_name}": applied,
                    f"controller_{j + 1}_{demand_name}": _scalar(result.value),
                    f"controller_{j + 1}_allocation": _scalar(result.allocation),
                    f"controller_{j + 1}_measured_carbody_acceleration_m_per_s2": _scalar(
                        measured.carbody_acceleration
                    ),
                    f"controller_{j + 1}_measured_carbody_velocity_m_per_s": _scalar(measured.carbody_velocity),
                    f"controller_{j + 1}_measured_deflection_m": _scalar(measured.deflection),
                    f"controller_{j + 1}_measured_deflection_rate_m_per_s": _scalar(measured.deflection_rate),
                }
            )
        for name, row in vehicle.outputs.items():
            row = np.asarray(row, dtype=float).reshape(-1)
            base_names = loop.output_names[loop.output_names.index(name) : loop.output_names.index(name) + 3]
            record.update(dict(zip(base_names, (row @ q, row @ dq, row @ acceleration), strict=True)))
        for i, name in enumerate(vehicle.track_input_names):
            record[name] = track_start[i]
        outputs[k] = [record[name] for name in loop.output_names]

        def derivative(
            time_in_step: float,
            x_now: np.ndarray,
            track_start: np.ndarray = track_start,
            track_end: np.ndarray = track_end,
            track_rate: np.ndarray = track_rate,
            commands: list[float] = applied_commands,
        ) -> np.ndarray:
            track_now = track_start + (time_in_step / dt) * (track_end - track_start)
            return dynamics(x_now, track_now, track_rate, commands)[0]

        if integrator == "rk4":
            x = rk4_steps(lambda fraction, state: derivative(fraction * dt, state), x, dt, loop.settings.substeps)
        else:
            from scipy.integrate import solve_ivp

            solution = solve_ivp(
                derivative,
                (0.0, dt),
                x,
                method="DOP853",
                rtol=relative_tolerance,
                atol=absolute_tolerance,
            )
            x = solution.y[:, -1]
        previous = applied_commands
        vehicle_state = x[: 2 * n]
        if not np.all(np.isfinite(x)) or np.max(np.abs(vehicle_state)) > loop.settings.state_limit:
            raise SimulationDivergedError(
                f"closed-loop state non-finite or beyond {loop.settings.state_limit} (SI) (reference simulator)",
                time_s=(k + 1) * dt,
            )
    return simulation_result(loop, states, outputs, state_vector(), parameter_vector, f"reference-{integrator}")
