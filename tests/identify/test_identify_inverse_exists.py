"""The inverse model exists for every law the constrained fit can return (issue 3, leftover of session 1: an
unconstrained c0 that turned down above 0.85 A made ``efclab run``'s identify stage fail with "force does not rise
with current at 0.15 m/s between 0.9 and 1 A").

Why it holds: on a yielded stroke at constant speed v (k0 = 0, z at z_y) the mid-stroke force is
F = c1 (F_y + c0e v)/(c0e + c1) when c1 v > F_y, else c1 v; both rise with F_y, c0e = c0/sqrt(1 + (b v)^2)
and c1. The fit constrains F_y, c0, c1 not to decrease with current and keeps b one constant, so the table rises.
"""

from __future__ import annotations

import json

import pytest

from efclab.errors import EfclabError
from efclab.identify.inverse import TABLE_VELOCITIES_M_PER_S, build_inverse_table
from efclab.identify.parameterisation import MODEL_FAMILY, model_settings
from efclab.identify.pipeline import DEFAULT_MODEL, IdentificationSettings
from efclab.identify.synthetic_tests import PAPER_LAG
from efclab.models.damper.mr_damper import CurrentLaw, MRDamperModel, default_damper_file

# The adversarial monotone case: F_y nearly flat, c0 rising far faster than c1 (so c1/(c0e + c1) falls with
# current), strong shear thinning (v_s = 20 mm/s), the identified z_y ~ 0.09 mm.
MONOTONE = CurrentLaw(
    alpha_N_per_m=(1.5e6, 1.0e5),
    gamma_per_m2=(1.2e8,),
    xi_per_m2=(0.0,),
    c0_Ns_per_m=(6.0, 4.0, -1.0),  # exp: d/di log c0 = 4 - 2 i >= 0 on 0-1 A
    c1_Ns_per_m=(9.0, 0.2),
    k1_N_per_m=(700.0,),
    c0_thinning_s_per_m=(50.0,),
    exponential=("c0_Ns_per_m", "c1_Ns_per_m"),
)
# Session 1's failure: c0 exp-quadratic turning down above 0.85 A.
TURNING_DOWN = CurrentLaw(
    alpha_N_per_m=(1.5e6, 1.0e5),
    gamma_per_m2=(1.45e8,),
    xi_per_m2=(-1.6e7,),
    c0_Ns_per_m=(6.7, 8.0, -4.7),  # d/di log c0 < 0 above 0.85 A
    c1_Ns_per_m=(10.0, 0.1),
    k1_N_per_m=(760.0,),
    exponential=("c0_Ns_per_m", "c1_Ns_per_m"),
)


def test_the_table_rises_with_current_for_a_monotone_law_with_shear_thinning():
    table = build_inverse_table(MRDamperModel(law=MONOTONE, lag=PAPER_LAG))
    assert table.force_N[-1][-1] > table.force_N[0][-1] > 0


def test_a_law_whose_c0_turns_down_has_no_inverse_table():
    """The check that the monotone constraint prevents does fire (upper currents, fast speeds only)."""
    with pytest.raises(EfclabError, match="does not rise with current"):
        build_inverse_table(
            MRDamperModel(law=TURNING_DOWN, lag=PAPER_LAG), TABLE_VELOCITIES_M_PER_S[-4:], (0.0, 0.8, 0.9, 1.0)
        )


def test_the_run_identifies_with_the_constrained_law():
    """efclab run (full) builds IdentificationSettings(seed=...) and only changes the starts; --quick fits nothing
    and loads the shipped damper, whose table load_damper_file checks."""
    settings = IdentificationSettings(seed=1)
    # every model of the family keeps the law monotone, whichever --model auto chooses
    assert all(model_settings(name, settings.hysteresis).monotone for name in MODEL_FAMILY)
    # the default is the model --model auto chose on the shipped data, as the shipped damper file records
    document = json.loads(default_damper_file().read_text(encoding="utf-8"))
    assert document["model_selection"]["chosen"] == settings.model == DEFAULT_MODEL
