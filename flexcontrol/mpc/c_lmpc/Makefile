# Builds mpc_loop: the generated linear MPC (OSQP's embedded solver) on the design model.
CC ?= cc
CFLAGS ?= -O2
# the generated model (explicit dynamics and tip position); any level gives the same results
# (no -ffast-math, no FMA contraction)
MODEL_CFLAGS ?= -O1
STD = -std=c99
INC = -I. -Iinc/public -Iinc/private
OSQP_OBJ = $(patsubst src/%.c,build/osqp_%.o,$(wildcard src/*.c))
OBJ = build/fc_mpc.o build/fc_workspace.o build/fc_model.o $(OSQP_OBJ)

all: mpc_loop

build:
	mkdir -p build

build/osqp_%.o: src/%.c | build
	$(CC) $(STD) $(CFLAGS) $(INC) -c $< -o $@

build/fc_workspace.o: fc_workspace.c fc_workspace.h | build
	$(CC) $(STD) $(CFLAGS) $(INC) -c $< -o $@

build/fc_mpc.o: fc_mpc.c fc_mpc.h fc_mpc_data.h | build
	$(CC) $(STD) $(CFLAGS) $(INC) -c $< -o $@

build/fc_model.o: fc_model.c fc_model.h | build
	$(CC) $(STD) $(MODEL_CFLAGS) $(INC) -c $< -o $@

mpc_loop: mpc_loop.c fc_loop.h fc_plant_data.h $(OBJ)
	$(CC) $(STD) $(CFLAGS) $(INC) mpc_loop.c $(OBJ) -o $@ -lm

clean:
	rm -rf build mpc_loop

.PHONY: all clean
