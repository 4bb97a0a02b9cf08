"""The barrier-PMP family: the barrier model (:mod:`.barrier`), the Newton solver whose loop
is the C controller beside it (:mod:`.newton`, ``pmp_controller.c``), its Riccati step
(:mod:`.riccati`), the closed-loop trial points and warm start (:mod:`.feedback`) and
Ohtsuka's C/GMRES (:mod:`.cgmres`)."""
