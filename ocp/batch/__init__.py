"""Many solves at once: a batch of trials run in parallel worker processes
through ``dask.distributed`` (``mrsolve batch``).

A batch file (TOML) has a ``[defaults]`` table and ``[[trial]]`` entries.
Their keys are ``name`` (the trial's folder under the output folder) and
``mrsolve solve``'s options by their long names (``model``, ``ik``,
``loads`` or ``id``, ``t0``, ``t1``, ``coordinates`` as a list,
``formulation = 4``, ``min-activation`` or ``min_activation``, ``whole =
true``, ``bound = {tendon_force = [0, 3]}``, ``emg-scale = [0.01, 5]``,
...); a trial's keys override the defaults (its ``id`` replaces their
``loads`` and its ``loads`` their ``id``: one choice, the source of the
joint torques; an empty string unsets a default file), and relative file
names are relative to the batch file. The
options are parsed by the solve command's own argument definitions
(:mod:`mrsolve.ocp.commands`), so a trial means what the same
``mrsolve solve`` command line means::

    [defaults]
    model = "subject01.osim"
    ik = "subject01_walk_IK.mot"
    loads = "subject01_walk_grf.xml"
    coordinates = ["hip_flexion_r", "knee_angle_r", "ankle_angle_r"]

    [[trial]]
    name = "cycle_1"
    t0 = 0.618
    t1 = 1.853

    [[trial]]
    name = "cycle_1_f4"
    t0 = 0.618
    t1 = 1.853
    formulation = 4

Every trial is checked before any work (:func:`read_trials`,
:func:`make_trials`): one that cannot run (an unknown key, a value an option
cannot take, a missing file) is an :class:`InvalidTrial`, recorded as failed
with its one-line error while the others run. A trial that fails without
results (invalid, or failed before solving) has the folder of an earlier
run's results removed (its error says so): a trial's folder never holds
results of an earlier definition of it. :func:`run_batch` then solves
the valid ones on a ``LocalCluster`` of single-threaded worker processes, or
on the workers of an existing scheduler; both go through one
:class:`distributed.Client`, which gets the largest problems first (so that
no long trial starts last while the other workers idle). Its output folder
holds

- ``<trial>/``: each trial's results as ``mrsolve solve`` writes them
  (:mod:`mrsolve.ocp.output`), with a ``"batch"`` entry in its
  ``summary.json`` (settings, input files' sizes and times, worker);
- ``summary.csv`` and ``summary.json``: one row per finished trial
  (:data:`COLUMNS`), rewritten (atomically) as each trial finishes.

Only the client writes the output folder: a worker solves in memory and
returns the trial's files, which the client puts in place with
:func:`mrsolve.models.files.replace_folder` (a whole folder, renamed into
place), so an interrupted batch leaves no half-written trial folder, and
workers need not share the client's file system for their results (only
for the inputs, which they read by absolute path). Re-running skips the
trials whose folder is complete (its ``summary.json`` records the same
problem, settings and input files: model, motion, loads or inverse dynamics,
not the data file a loads ``.xml`` names); ``force=True`` redoes them.

Each worker process keeps the motions it has loaded (model read, Pinocchio
skeleton built, coordinates checked) keyed by the files' paths, sizes and
modification times, so the trials of one model and motion on a worker read
and build them once (:func:`cached_motion`). IPOPT's linear solver MUMPS
uses a threaded BLAS that busy-waits: two gait2392 solves at once with the
default threads on two cores took 13.0 s each against 7.7 s for one alone
(and 7.7 s each with one thread), so the workers run with one BLAS/OpenMP
thread (:data:`WORKER_ENV`) and one task at a time.

dask is imported only when a batch runs; the rest of mrsolve does not need
it (``pip install "mrsolve[batch]"``).

The modules:

- :mod:`~mrsolve.ocp.batch.trials`: the batch file and its trials;
- :mod:`~mrsolve.ocp.batch.worker`: what a worker runs (one trial, its
  motion cache);
- :mod:`~mrsolve.ocp.batch.rows`: a trial's line of the summary;
- :mod:`~mrsolve.ocp.batch.folder`: the batch's output folder (complete
  trial folders, the lock, the summary files);
- :mod:`~mrsolve.ocp.batch.progress`: the progress display;
- :mod:`~mrsolve.ocp.batch.cluster`: the dask client (LocalCluster or a
  scheduler's workers);
- :mod:`~mrsolve.ocp.batch.order`: the largest problems first;
- :mod:`~mrsolve.ocp.batch.run`: :func:`run_batch`.
"""

from .folder import BATCH_SCHEMA, completed_row
from .order import spanning_muscles
from .progress import BatchStatus, ProgressBar, status_line
from .rows import COLUMNS, TrialRow
from .run import BatchReport, run_batch
from .trials import (
    InvalidTrial,
    SolveSettings,
    Trial,
    TrialError,
    make_trial,
    make_trials,
    read_trials,
)
from .worker import WORKER_ENV, TrialOutcome, cached_motion, solve_trial

__all__ = [
    "BATCH_SCHEMA",
    "COLUMNS",
    "WORKER_ENV",
    "BatchReport",
    "BatchStatus",
    "InvalidTrial",
    "ProgressBar",
    "SolveSettings",
    "Trial",
    "TrialError",
    "TrialOutcome",
    "TrialRow",
    "cached_motion",
    "completed_row",
    "make_trial",
    "make_trials",
    "read_trials",
    "run_batch",
    "solve_trial",
    "spanning_muscles",
    "status_line",
]
