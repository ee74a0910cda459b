"""mrsolve.ocp: the muscle redundancy problem as optimal control (De Groote
et al. 2016), transcribed by direct collocation and solved with IPOPT.

- :mod:`~mrsolve.ocp.problem`: the problem (:class:`ProblemSpec` in files and
  settings; :func:`build_problem`);
- :mod:`~mrsolve.ocp.formulations`: the paper's four formulations;
- :mod:`~mrsolve.ocp.transcription`: Radau (LGR) and trapezoidal collocation;
- :mod:`~mrsolve.ocp.layout`: where every variable and constraint sits in
  the NLP;
- :mod:`~mrsolve.ocp.nlp`: the NLP of a problem, formulation and
  transcription;
- :mod:`~mrsolve.ocp.derivatives`: its exact derivatives, assembled;
- :mod:`~mrsolve.ocp.solver`: IPOPT (:func:`solve`, :class:`Solver`);
- :mod:`~mrsolve.ocp.blocks`: independent parts solved one after the other;
- :mod:`~mrsolve.ocp.guess`: the paper's initial guesses;
- :mod:`~mrsolve.ocp.solution`: a solution's trajectories;
- :mod:`~mrsolve.ocp.static_optimization`: static optimization;
- :mod:`~mrsolve.ocp.costate`, :mod:`~mrsolve.ocp.verification`: the
  paper's optimality checks;
- :mod:`~mrsolve.ocp.output`: a solve's output folder (write, read, rebuild);
- :mod:`~mrsolve.ocp.examples`: the example problems on the shared data;
- :mod:`~mrsolve.ocp.commands`: ``mrsolve solve``, ``static``, ``run``,
  ``verify``.
"""

from mrsolve.models.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        ".output": ("Result", "read_result", "write_solution", "write_static"),
        ".problem": ("Bounds", "MuscleRedundancyProblem", "ProblemSpec", "build_problem"),
        ".solution": ("Solution",),
        ".solver": ("Solver", "SolverOptions", "solve"),
        ".static_optimization": ("StaticSolution", "static_optimization"),
    },
)
