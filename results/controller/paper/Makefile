CC ?= cc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra

main: main.c seattune_controller.c seattune_controller_casadi.c
	$(CC) $(CFLAGS) -o $@ $^ -lm
