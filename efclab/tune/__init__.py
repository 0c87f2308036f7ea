"""Tuning of the EFC parameters (c_sky, alpha, beta) on the L_tos objective of the paper's Eq. 39.

Pipeline: an :class:`~efclab.tune.objective.Objective` (a picklable callable of a parameter point) is evaluated
in deterministic batches on any ``concurrent.futures.Executor`` (:mod:`efclab.parallel`); every evaluation
is logged (:mod:`efclab.tune.evaluation`); the multi-start optimiser (:mod:`efclab.tune.optimise`) and the
paper's grid study (:mod:`efclab.tune.grid`) both drive that machinery, and :mod:`efclab.export.config` writes the
tuned controller. Heavy libraries are imported by the modules that need them, not here.
"""
