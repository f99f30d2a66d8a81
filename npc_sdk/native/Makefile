# libnpc_runtime: C99, libc and libm only.
#   make            builds $(O)/libnpc_runtime.so (O defaults to this folder)
#   make sanitize   builds $(O)/libnpc_runtime_asan.so and the test drivers under ASan and UBSan
# Engine integrators can also compile src/*.c into their own build (include/ holds the header).
CC ?= cc
CFLAGS ?= -O2
O ?= .
WARN = -std=c99 -Wall -Wextra -Werror -pedantic
SAN = -O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=undefined
SRC = src/json.c src/check.c src/anim.c src/controller.c src/observation.c src/route.c src/sampling.c src/group.c src/ort.c
DEPS = $(SRC) $(wildcard src/*.h) include/npc_runtime.h

$(O)/libnpc_runtime.so: $(DEPS)
	$(CC) $(WARN) $(CFLAGS) -fPIC -shared -Iinclude -o $@ $(SRC) -lm

$(O)/libnpc_runtime_asan.so: $(DEPS)
	$(CC) $(WARN) $(SAN) -fPIC -shared -Iinclude -o $@ $(SRC) -lm

$(O)/conformance: $(DEPS) tests/conformance.c
	$(CC) $(WARN) $(SAN) -Iinclude -Isrc -o $@ tests/conformance.c $(SRC) -lm

$(O)/group_driver: $(DEPS) tests/group_driver.c
	$(CC) $(WARN) $(SAN) -Iinclude -o $@ tests/group_driver.c $(SRC) -lm

# The controller FMU's binary (npc-sdk export-fmu --native writes GEN/fmu_variables.h first).
FMI_INCLUDE ?= .
GEN ?= .
FMU_SRC = fmu/npc_fmu.c src/json.c src/check.c src/anim.c src/controller.c
$(O)/NpcControllerNative.so: $(FMU_SRC) $(wildcard src/*.h) $(GEN)/fmu_variables.h
	$(CC) $(WARN) $(CFLAGS) -fPIC -shared -fvisibility=hidden -Iinclude -Isrc -I$(GEN) -I$(FMI_INCLUDE) -o $@ $(FMU_SRC) -lm

sanitize: $(O)/libnpc_runtime_asan.so $(O)/conformance $(O)/group_driver

clean:
	rm -f $(O)/libnpc_runtime.so $(O)/libnpc_runtime_asan.so $(O)/conformance $(O)/group_driver

.PHONY: sanitize clean
