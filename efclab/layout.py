"""The results folder's layout (docs/results.md): sub-folders and file names, relative to the results folder.

Part of the ground floor: the one home of these names, for the verbs that write the files, the run pipeline and
the report that reads them.
"""

from __future__ import annotations

IDENTIFY_FOLDER = "identify"
SWEEP_FOLDER = "sweep"
COMPARE_FOLDER = "compare"
TUNE_FOLDER = "tune"

MANIFEST = "manifest.json"
IDENTIFY_DAMPER = IDENTIFY_FOLDER + "/damper.json"
IDENTIFY_FIT = IDENTIFY_FOLDER + "/fit.csv"
IDENTIFY_BANDS = IDENTIFY_FOLDER + "/bands.csv"
IDENTIFY_CURVES = IDENTIFY_FOLDER + "/curves.csv"
IDENTIFY_STEPS = IDENTIFY_FOLDER + "/steps.csv"
IDENTIFY_INVERSE_MAP = IDENTIFY_FOLDER + "/inverse_map.csv"
SWEEP_TABLE = SWEEP_FOLDER + "/sweep.csv"
SWEEP_BETA_STUDY = SWEEP_FOLDER + "/beta_study.csv"
COMPARE_INDICES = COMPARE_FOLDER + "/indices.csv"
COMPARE_MOVING_SPERLING = COMPARE_FOLDER + "/moving_sperling.csv"
COMPARE_SPECTRA = COMPARE_FOLDER + "/spectra.csv"
COMPARE_TIME_HISTORIES = COMPARE_FOLDER + "/time_histories.csv"
COMPARE_SPEED_RAMP = COMPARE_FOLDER + "/speed_ramp.csv"
COMPARE_DELAY = COMPARE_FOLDER + "/delay.csv"
TUNE_RESULT = TUNE_FOLDER + "/tune.json"
TUNE_EVALUATIONS = TUNE_FOLDER + "/evaluations.csv"
TUNE_GRID = TUNE_FOLDER + "/grid.csv"
TUNE_CONFIG = TUNE_FOLDER + "/efc.toml"
TUNE_C_CODE = TUNE_FOLDER + "/c"
REPORT = "report.pdf"
