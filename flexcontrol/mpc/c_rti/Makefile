# Builds mpc_loop (closed loop on the design model) and mpc_replay (torques for sampled states).
# DAQP is compiled with the flags of its Python package (daqp 0.11.0's setup.py), so that the
# generated controller and the Python one make the same floating-point operations.
CC ?= cc
# -O3 steps in about two thirds of -O2's time; any level gives the same results (no -ffast-math,
# no FMA contraction: IEEE arithmetic in the written order)
CFLAGS ?= -O3
# the generated model (the ODE with its Jacobian, about 0.1 MB, and the RK4 sensitivities on it)
MODEL_CFLAGS ?= -O3
STD = -std=c99
DAQP_FLAGS = -O3 -fassociative-math -fno-signed-zeros -fno-trapping-math
INC = -I. -Idaqp/include
DAQP_OBJ = $(patsubst daqp/src/%.c,build/daqp_%.o,$(wildcard daqp/src/*.c))
OBJ = build/fc_rti.o build/fc_model.o $(DAQP_OBJ)

all: mpc_loop mpc_replay

build:
	mkdir -p build

build/daqp_%.o: daqp/src/%.c | build
	$(CC) $(STD) $(DAQP_FLAGS) $(INC) -c $< -o $@

build/fc_model.o: fc_model.c fc_model.h | build
	$(CC) $(STD) $(MODEL_CFLAGS) $(INC) -c $< -o $@

build/fc_rti.o: fc_rti.c fc_rti.h fc_rti_data.h fc_model.h | build
	$(CC) $(STD) $(CFLAGS) $(INC) -c $< -o $@

mpc_loop: mpc_loop.c fc_loop.h fc_plant_data.h $(OBJ)
	$(CC) $(STD) $(CFLAGS) $(INC) mpc_loop.c $(OBJ) -o $@ -lm

mpc_replay: mpc_replay.c $(OBJ)
	$(CC) $(STD) $(CFLAGS) $(INC) mpc_replay.c $(OBJ) -o $@ -lm

clean:
	rm -rf build mpc_loop mpc_replay

.PHONY: all clean
