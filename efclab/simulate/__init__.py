"""Closed-loop simulation: the compiled simulator, its NumPy reference, track input sequences, the frequency sweep.

ClosedLoop(vehicle, dampers, strategies, sensing, settings)   the system, one symbolic step
CompiledSimulator(loop).simulate(track_inputs, ...)           compiled (cached) C loop over the steps
simulate_reference(loop, track_inputs, ...)                   plain NumPy per-step loop, same closed loop
run_sweep(strategies, SweepSettings(...))                     the half-vehicle frequency sweep (Figs. 5-7)
"""

from efclab.codegen import CompilerSettings, Stepper, cache_directory, compile_stepper
from efclab.simulate.closed_loop import ClosedLoop, CompiledSimulator, SimulationSettings, simulate
from efclab.simulate.inputs import control_grid, delayed_track_inputs, sampled_track_inputs, sinusoidal_input
from efclab.simulate.reference import simulate_reference
from efclab.simulate.result import SimulationResult

__all__ = [
    "ClosedLoop",
    "CompiledSimulator",
    "CompilerSettings",
    "SimulationResult",
    "SimulationSettings",
    "Stepper",
    "cache_directory",
    "compile_stepper",
    "control_grid",
    "delayed_track_inputs",
    "sampled_track_inputs",
    "simulate",
    "simulate_reference",
    "sinusoidal_input",
]
