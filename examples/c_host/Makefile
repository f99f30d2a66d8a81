# Build the example host against a libnpc_sdk.so made by `npc-sdk build-capi -o $(CAPI)`.
CAPI ?= ../../build/capi
CC ?= gcc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror

c_host: main.c $(CAPI)/npc_sdk.h $(CAPI)/libnpc_sdk.so
	$(CC) $(CFLAGS) -I$(CAPI) -o $@ main.c -L$(CAPI) -lnpc_sdk -Wl,-rpath,$(abspath $(CAPI)) -lm

# The host that leaves the sensing to the core (the native build only: npc_runtime.h's level calls).
sensed: sensed.c $(CAPI)/npc_runtime.h $(CAPI)/libnpc_sdk.so
	$(CC) $(CFLAGS) -I$(CAPI) -o $@ sensed.c -L$(CAPI) -lnpc_sdk -Wl,-rpath,$(abspath $(CAPI)) -lm

clean:
	rm -f c_host sensed

.PHONY: clean
