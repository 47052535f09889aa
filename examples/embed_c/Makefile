# Build the embedding example against generated code:
#   make GEN=path/to/generated/dir     (default: ./gen, made by `treesynth compile`)
GEN ?= gen
NAME = treesynth_RRoRRcRcRx_m3
CC ?= cc

embed: main.c $(GEN)/$(NAME).c $(GEN)/$(NAME).h
	$(CC) -O2 -I$(GEN) main.c $(GEN)/$(NAME).c -o $@ -lm

$(GEN)/$(NAME).c $(GEN)/$(NAME).h:
	treesynth compile "RR-(RR,R,R)" -o $(GEN)

run: embed
	./embed ../../../shared/data/table5_task.json ../../../shared/data/table6_solution.json
