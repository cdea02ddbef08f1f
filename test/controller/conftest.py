"""Fixtures the controller tests share, defined in law_cases.

Re-exported here so that a test module uses one by naming it as a parameter, without importing the
fixture under the parameter's name (which would shadow the import).
"""
from law_cases import model, paper_cfg  # noqa: F401
