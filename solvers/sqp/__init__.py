"""The SQP on successive linearisations: the solver (:mod:`solvers.sqp.solver`), its
transcription of the problem into stage-wise QPs (:mod:`solvers.sqp.transcription`), its
iterations in C (:mod:`solvers.sqp.engine`) and the QP backends it calls
(:mod:`solvers.sqp.backends`, one module per backend), with the hand-written C of the
engine and of the QP backends in ``native/`` (:data:`NATIVE`)."""

from pathlib import Path

NATIVE = Path(__file__).resolve().parent / "native"
"""Folder of the SQP family's hand-written C sources (the engine, the stage-wise QP
solvers, the HPIPM and OSQP glue)."""
