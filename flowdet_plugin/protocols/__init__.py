"""Closed-loop test suites on the industry's grids (Euro NCAP AEB / ACC, UN R152): ``suite`` (the YAML and
its cases), ``scoring`` (bands, points, pass/fail as each protocol scores), ``measure`` (a case's trace to
its measured values), ``task`` (one case under one perception condition), ``results`` (suite.json, JUnit)."""
