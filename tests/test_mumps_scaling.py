"""MUMPS's row/column scaling is switched on only for badly scaled starts
(``SolverOptions.mumps_scaling="auto"``, :data:`BADLY_SCALED_START`).

- the paper's arbitrary and hot guesses on gait10dof18musc's right leg are
  ordinary starts for the implicit formulations 3 and 4: largest constraint
  value below the threshold by orders of magnitude, no scaling; the
  explicit formulations' defects there reach 1e6-1e137 (the inverse
  force-velocity curve of weakly active muscles), which is scaled;
- formulation 4 from the arbitrary guess on gait2392's right leg (fiber
  lengths of 1 stretch tendons to ~1e12 F_M0) is far above it and gets
  ICNTL(8) = 8;
- ``on`` and ``off`` force it; anything else is refused.
"""

from __future__ import annotations

import numpy as np
import pytest
from mrsolve.models.exceptions import OptionError
from mrsolve.ocp.formulations import formulation
from mrsolve.ocp.guess import initial_guess
from mrsolve.ocp.nlp import transcribe
from mrsolve.ocp.solver import BADLY_SCALED_START, SolverOptions, nlpsol_options, start_violation
from mrsolve.ocp.transcription import make
from shared_data import example_problem

INTERVALS = 10
#: Ordinary starts stay this far below the threshold (seen: 12 to 1.6e3).
MARGIN = 1e2


@pytest.fixture(scope="module")
def simple():
    return example_problem("gait10dof18musc")


def _scaling(t, w0, **kw):
    return nlpsol_options(t, SolverOptions(**kw), w0)["ipopt"]["mumps_scaling"]


@pytest.mark.parametrize("guess", ["arbitrary", "hot"])
@pytest.mark.parametrize("number", [3, 4])
def test_ordinary_starts_are_not_scaled(simple, number, guess):
    t = transcribe(simple, formulation(number), make("lgr", INTERVALS))
    w0 = initial_guess(t, guess)
    assert 0.0 < start_violation(t, w0) < BADLY_SCALED_START / MARGIN
    assert _scaling(t, w0) == 0


@pytest.mark.parametrize("guess", ["arbitrary", "hot"])
@pytest.mark.parametrize("number", [1, 2])
def test_explicit_starts_are_scaled(simple, number, guess):
    t = transcribe(simple, formulation(number), make("lgr", INTERVALS))
    w0 = initial_guess(t, guess)
    assert start_violation(t, w0) > BADLY_SCALED_START
    assert _scaling(t, w0) == 8


def test_fiber_lengths_of_one_on_gait2392_are_scaled():
    """The paper's arbitrary guess as printed (every fiber length 1) stretches
    gait2392's short tendons to forces of ~1e12 F_M0; the arbitrary guess
    clips them (mrsolve.ocp.guess), so its start is an ordinary one."""
    t = transcribe(example_problem("gait2392"), formulation(4), make("lgr", INTERVALS))
    clipped = initial_guess(t, "arbitrary")
    assert start_violation(t, clipped) < BADLY_SCALED_START / MARGIN
    assert _scaling(t, clipped) == 0
    x, u = t.layout.split(clipped)
    x[t.layout.x.rows("fiber_length")] = 1.0
    printed = t.layout.join(x, u)
    assert start_violation(t, printed) > 1e3 * BADLY_SCALED_START
    assert _scaling(t, printed) == 8
    assert _scaling(t, printed, mumps_scaling="off") == 0


def test_forced_and_refused(simple):
    t = transcribe(simple, formulation(3), make("lgr", INTERVALS))
    w0 = initial_guess(t, "arbitrary")
    assert _scaling(t, w0, mumps_scaling="on") == 8
    assert _scaling(t, None) == 0  # no start known: unscaled
    with pytest.raises(OptionError, match="mumps_scaling"):
        _scaling(t, w0, mumps_scaling="sometimes")
    assert np.isfinite(start_violation(t, w0))
