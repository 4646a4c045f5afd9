"""The error every solver raises when it gives up (it says where and why)."""
from __future__ import annotations


class SolverError(RuntimeError):
    """Newton failure. Attributes: step, load, history (list of dicts), last_good (dict)."""

    def __init__(self, message, step=None, load=None, history=None, last_good=None):
        super().__init__(message)
        self.step = step
        self.load = load
        self.history = history or []
        self.last_good = last_good
