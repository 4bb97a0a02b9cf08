# Build the exported controller library (libmompc.a) and its closed-loop driver
# (closed_loop) with gcc; written by `python -m benchmarks export`.
#
#   make                      builds ./closed_loop
#   ./closed_loop             runs the scenario's closed loop, writes ./steps.csv
#   make CC=arm-none-eabi-gcc CFLAGS="-O2 -mcpu=cortex-m7 ..." libmompc.a   (a target)
#
# The library is mompc_controller.c and the CasADi-generated mompc_fn_*.c (the solver's
# functions, the heading re-wrap and the logistic weight); the driver adds closed_loop.c
# and the generated plant and path distance sim_fn_*.c.
# -ffp-contract=off keeps a*b+c as two roundings (no fused multiply-add), as the suite's
# Python-called controller computes it: the trajectories then agree to round-off.
CC = gcc
CFLAGS = -O2 -std=c99 -ffp-contract=off
WARNINGS = -Wall -Wextra
LDLIBS = -lm
AR = ar

LIB_SRC = mompc_controller.c $(sort $(wildcard mompc_fn_*.c))
SIM_SRC = closed_loop.c $(sort $(wildcard sim_fn_*.c))
HEADERS = $(wildcard *.h)

closed_loop: $(SIM_SRC:.c=.o) libmompc.a
	$(CC) $(CFLAGS) -o $@ $(SIM_SRC:.c=.o) libmompc.a $(LDLIBS)

libmompc.a: $(LIB_SRC:.c=.o)
	$(AR) rcs $@ $^

# generated code: no warnings asked (it declares what it may not use)
mompc_fn_%.o: mompc_fn_%.c $(HEADERS)
	$(CC) $(CFLAGS) -c $< -o $@

sim_fn_%.o: sim_fn_%.c $(HEADERS)
	$(CC) $(CFLAGS) -c $< -o $@

%.o: %.c $(HEADERS)
	$(CC) $(CFLAGS) $(WARNINGS) -c $< -o $@

clean:
	rm -f *.o libmompc.a closed_loop

.PHONY: clean
