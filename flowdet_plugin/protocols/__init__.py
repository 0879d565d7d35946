"""Closed-loop test suites on the industry's grids (Euro NCAP AEB / ACC, UN R152).

- ``suite``: the suite YAML; ``cases``: a family's grid of cases as ScenarioSpecs;
- ``conditions``: perception conditions by name; ``task``: one case under one condition, in a worker;
  ``run``: every case x condition x seed, resumable (``flowdet test-scenarios SUITE``);
- ``measure``: a case's trace to its measured values; ``scoring``: bands, points and pass/fail as
  each protocol scores; ``results``: suite.json and JUnit; ``summary``: suite.md and the terminal.
"""
