"""The SQP on successive linearisations: the solver (:mod:`solvers.sqp.solver`), its
transcription of the problem into stage-wise QPs (:mod:`solvers.sqp.transcription`), its
iterations in C (:mod:`solvers.sqp.engine`) and the QP backends it calls
(:mod:`solvers.sqp.backends`, one module per backend)."""
