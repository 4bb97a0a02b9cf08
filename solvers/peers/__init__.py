"""The peers: the solvers the suite compares its own with, each at its best configuration
for this problem. IPOPT through CasADi, the reference (:mod:`.ipopt_casadi`); FATROP and
CasADi's SQP on the same multiple-shooting NLP (:mod:`.casadi_nlp`); do-mpc
(:mod:`.dompc`); acados (:mod:`.acados_ocp`: the solver, :mod:`.acados_build` its generated
code and library, :mod:`.acados_install` the wheel and its private libraries,
:mod:`.acados_codegen` the rendering of acados's templates, ``acados_step.c`` the one-call
glue)."""
