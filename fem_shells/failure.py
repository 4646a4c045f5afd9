"""How a run fails: every stage runs under one guard that writes ``results.json["failure"]``
(stage, reason, step, load, last converged state, residual history) and the last
converged shape, then raises :class:`SolverFailure` (``fem-shells`` exit status 3).
Bad input (SceneError) passes through unchanged (exit status 2).
"""
from __future__ import annotations

import logging
import traceback

from fem_shells import io
from fem_shells.scene import SceneError
from fem_shells.solvers.errors import SolverError


class SolverFailure(RuntimeError):
    """A solver gave up; the message says where and why, results so far are on disk.

    ``report`` holds the stage, step, load, last converged state and residual history.
    """

    def __init__(self, message: str, report: dict):
        super().__init__(message)
        self.report = report


class StageGuard:
    """``with stage("name"):`` runs one stage of a run; any failure in it (a SolverError,
    a singular matrix, a PETSc error, too few eigenpairs, a refused base state) is
    written to ``results.json["failure"]`` (stage, reason, step, load, last converged
    state, residual history) with the last state's shape, logged (with its traceback, in
    log.txt only) and raised as :class:`SolverFailure` (exit status 3).  Bad input
    (SceneError) passes through unchanged.  New stages get this by using it."""

    def __init__(self, results, log, out, scene):
        self.results, self.log, self.out, self.scene, self.model = results, log, out, scene, None
        self.name = None

    def __call__(self, name):
        self.name = name
        return self

    def __enter__(self):
        return self

    def __exit__(self, kind, err, tb):
        if err is None or isinstance(err, SceneError) or not isinstance(err, Exception):
            return False
        # a stage that made its own report (SolverFailure) keeps it; anything else gets one here
        report = err.report if isinstance(err, SolverFailure) else failure_report(self.name, err)
        report.setdefault("stage", self.name)
        report.setdefault("reason", report.get("message", str(err)))
        self.results["failure"] = report
        self.log.error("%s failed: %s", self.name, report["reason"])
        _traceback_to_log_file(self.log, f"{self.name} failure", (kind, err, tb))
        if self.model is not None and self.scene["output"]["xdmf"] and self.name != "output":
            try:  # the last converged state, to look at or restart from
                io.write_shape(self.out, self.model)
            except Exception as write_err:  # noqa: BLE001 (the failure report is already on disk)
                self.log.error("could not write the last state: %s", write_err)
        if isinstance(err, SolverFailure):
            return False
        raise SolverFailure(f"{self.name}: {report['reason']}", report) from err


def _traceback_to_log_file(log, what: str, exc_info) -> None:
    """The traceback goes to log.txt only (for developers), never to the console."""
    text = "".join(traceback.format_exception(*exc_info))
    for handler in log.handlers:
        if isinstance(handler, logging.FileHandler):
            handler.stream.write(f"traceback of the {what} (for developers):\n{text}")
            handler.flush()


def failure_report(stage: str, err: BaseException, **extra) -> dict:
    """results.json["failure"]: stage, reason, and for a SolverError its step, load, history;
    ``extra`` fields (e.g. ``parameter``, ``points``) are added."""
    reason = str(err) if isinstance(err, SolverError) else f"{type(err).__name__}: {err}"
    report = {"stage": stage, "reason": reason, "message": reason, "step": None, "load": None,
              "last_converged": None, "history": []}
    report.update(step=getattr(err, "step", None), load=getattr(err, "load", None))
    if isinstance(err, SolverError):
        report.update(last_converged=err.last_good, history=err.history)
    report.update(extra)
    return report
