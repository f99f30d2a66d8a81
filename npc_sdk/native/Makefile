# libnpc_runtime: C99, libc and libm only.
#   make            builds $(O)/libnpc_runtime.so (O defaults to this folder)
#   make sanitize   builds $(O)/libnpc_runtime_asan.so and the test drivers under ASan and UBSan
#   make $(O)/vectors  the golden vector replay (vectors DIR)
#   make windows    the Windows x64 DLL and drivers into $(O)/win64 (mingw-w64; wine64 runs them)
# Engine integrators can also compile src/*.c into their own build (include/ holds the header).
CC ?= cc
CFLAGS ?= -O2
O ?= .
WARN = -std=c99 -Wall -Wextra -Werror -pedantic -DNPC_BUILD
# Only NPC_API functions leave the library: the core's internals (json_parse, ctl_step, ...) stay hidden.
HIDE = -fvisibility=hidden
SAN = -O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=undefined
SRC = src/error.c src/json.c src/check.c src/anim.c src/controller.c src/observation.c src/route.c src/sampling.c src/group.c src/ort.c src/level.c
DEPS = $(SRC) $(wildcard src/*.h) include/npc_runtime.h

$(O)/libnpc_runtime.so: $(DEPS)
	$(CC) $(WARN) $(CFLAGS) $(HIDE) -fPIC -shared -Iinclude -o $@ $(SRC) -lm

$(O)/libnpc_runtime_asan.so: $(DEPS)
	$(CC) $(WARN) $(SAN) $(HIDE) -fPIC -shared -Iinclude -o $@ $(SRC) -lm

$(O)/conformance: $(DEPS) tests/conformance.c
	$(CC) $(WARN) $(SAN) -Iinclude -Isrc -o $@ tests/conformance.c $(SRC) -lm

$(O)/group_driver: $(DEPS) tests/group_driver.c
	$(CC) $(WARN) $(SAN) -Iinclude -o $@ tests/group_driver.c $(SRC) -lm

# The golden vector replay (spec/vectors): `vectors DIR` replays them on the core.
$(O)/vectors: $(DEPS) tests/vectors.c
	$(CC) $(WARN) $(CFLAGS) -Iinclude -Isrc -o $@ tests/vectors.c $(SRC) -lm

$(O)/vectors_asan: $(DEPS) tests/vectors.c
	$(CC) $(WARN) $(SAN) -Iinclude -Isrc -o $@ tests/vectors.c $(SRC) -lm

# The controller FMU's binary (npc-sdk export-fmu --native writes GEN/fmu_variables.h first).
FMI_INCLUDE ?= .
GEN ?= .
FMU_SRC = fmu/npc_fmu.c src/error.c src/json.c src/check.c src/anim.c src/controller.c
$(O)/NpcControllerNative.so: $(FMU_SRC) $(wildcard src/*.h) $(GEN)/fmu_variables.h
	$(CC) $(WARN) $(CFLAGS) -DNPC_STATIC -fPIC -shared -fvisibility=hidden -Iinclude -Isrc -I$(GEN) -I$(FMI_INCLUDE) -o $@ $(FMU_SRC) -lm


# Windows x64, cross-built with mingw-w64 (Debian's gcc-mingw-w64-x86-64-posix): the C ABI's DLL with
# its import library, and the conformance and golden vector drivers, static (wine64 runs them).
WINCC ?= x86_64-w64-mingw32-gcc-posix
WIN = $(O)/win64
WINFLAGS = -std=c99 -Wall -Wextra -Werror -pedantic -DNPC_BUILD -O2 -Iinclude -Isrc
windows: $(WIN)/npc_sdk.dll $(WIN)/vectors.exe $(WIN)/conformance.exe

$(WIN)/npc_sdk.dll: $(DEPS)
	mkdir -p $(WIN)
	$(WINCC) $(WINFLAGS) -shared -o $@ $(SRC) -static-libgcc -Wl,--out-implib,$(WIN)/libnpc_sdk.dll.a -Wl,-Bstatic -lpthread

$(WIN)/vectors.exe: $(DEPS) tests/vectors.c
	mkdir -p $(WIN)
	$(WINCC) $(WINFLAGS) -o $@ tests/vectors.c $(SRC) -static -lpthread

$(WIN)/conformance.exe: $(DEPS) tests/conformance.c
	mkdir -p $(WIN)
	$(WINCC) $(WINFLAGS) -o $@ tests/conformance.c $(SRC) -static -lpthread

# Its Windows x64 binary (mingw-w64), and a minimal FMI master to drive either binary in the tests.
$(O)/NpcControllerNative.dll: $(FMU_SRC) $(wildcard src/*.h) $(GEN)/fmu_variables.h
	$(WINCC) $(WINFLAGS) -DNPC_STATIC -shared -I$(GEN) -I$(FMI_INCLUDE) -o $@ $(FMU_SRC) -static-libgcc -Wl,-Bstatic -lpthread

$(O)/fmu_master: tests/fmu_master.c
	$(CC) $(WARN) $(CFLAGS) -I$(FMI_INCLUDE) -o $@ tests/fmu_master.c

$(WIN)/fmu_master.exe: tests/fmu_master.c
	mkdir -p $(WIN)
	$(WINCC) $(WINFLAGS) -I$(FMI_INCLUDE) -o $@ tests/fmu_master.c -static

sanitize: $(O)/libnpc_runtime_asan.so $(O)/conformance $(O)/group_driver $(O)/vectors_asan

clean:
	rm -f $(O)/libnpc_runtime.so $(O)/libnpc_runtime_asan.so $(O)/conformance $(O)/group_driver $(O)/vectors $(O)/vectors_asan

.PHONY: sanitize windows clean
