/* A minimal FMI 2.0 co-simulation master for the native controller FMU's binary, on Linux (dlopen)
 * and Windows (LoadLibrary, under wine64 in the tests):
 *   fmu_master BINARY GUID RESOURCE_URI SCHEDULE VR_COMMAND VR_GROUND VR_OUT...
 * SCHEDULE lines: "COMMAND GROUND_HEIGHT H", one communication step each. After initialisation and
 * after every step it prints the VR_OUT reals with %.17g on one line; a refused step prints
 * "discard" and the master ends. Exit 0 when every call succeeded. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#ifdef _WIN32
#define WIN32_LEAN_AND_MEAN
#include <windows.h>
#else
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#endif

#include "fmi2Functions.h"

static void *symbol(void *lib, const char *name) {
    void *p;
#ifdef _WIN32
    FARPROC f = GetProcAddress((HMODULE)lib, name);
    memcpy(&p, &f, sizeof p);
#else
    p = dlsym(lib, name);
#endif
    if (!p) {
        fprintf(stderr, "fmu_master: the binary has no %s\n", name);
        exit(2);
    }
    return p;
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    va_list ap;
    (void)env, (void)name;
    fprintf(stderr, "[%d %s] ", (int)status, category);
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fprintf(stderr, "\n");
}

static void *allocate(size_t n, size_t size) { return calloc(n, size); }

int main(int argc, char **argv) {
    void *lib;
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *leave;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2CallbackFunctions cb = {logger, allocate, free, NULL, NULL};
    fmi2Component c;
    fmi2ValueReference vr_command, vr_ground, outs[32];
    fmi2Real values[32], t = 0.0, ground, h;
    fmi2Integer command;
    FILE *schedule;
    int n_out, k;
    if (argc < 8 || argc - 7 > 32) {
        fprintf(stderr, "usage: fmu_master BINARY GUID RESOURCE_URI SCHEDULE VR_COMMAND VR_GROUND VR_OUT...\n");
        return 2;
    }
#ifdef _WIN32
    lib = (void *)LoadLibraryA(argv[1]);
#else
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
#endif
    if (!lib) {
        fprintf(stderr, "fmu_master: %s cannot be loaded\n", argv[1]);
        return 2;
    }
    memcpy(&instantiate, (void *[]){symbol(lib, "fmi2Instantiate")}, sizeof instantiate);
    memcpy(&setup, (void *[]){symbol(lib, "fmi2SetupExperiment")}, sizeof setup);
    memcpy(&enter, (void *[]){symbol(lib, "fmi2EnterInitializationMode")}, sizeof enter);
    memcpy(&leave, (void *[]){symbol(lib, "fmi2ExitInitializationMode")}, sizeof leave);
    memcpy(&set_integer, (void *[]){symbol(lib, "fmi2SetInteger")}, sizeof set_integer);
    memcpy(&set_real, (void *[]){symbol(lib, "fmi2SetReal")}, sizeof set_real);
    memcpy(&get_real, (void *[]){symbol(lib, "fmi2GetReal")}, sizeof get_real);
    memcpy(&do_step, (void *[]){symbol(lib, "fmi2DoStep")}, sizeof do_step);
    memcpy(&terminate, (void *[]){symbol(lib, "fmi2Terminate")}, sizeof terminate);
    memcpy(&free_instance, (void *[]){symbol(lib, "fmi2FreeInstance")}, sizeof free_instance);
    vr_command = (fmi2ValueReference)atoi(argv[5]);
    vr_ground = (fmi2ValueReference)atoi(argv[6]);
    n_out = argc - 7;
    for (k = 0; k < n_out; k++) outs[k] = (fmi2ValueReference)atoi(argv[7 + k]);
    if (!(c = instantiate("npc", fmi2CoSimulation, argv[2], argv[3], &cb, fmi2False, fmi2False))) {
        fprintf(stderr, "fmu_master: fmi2Instantiate failed\n");
        return 1;
    }
    if (setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning || enter(c) > fmi2Warning || leave(c) > fmi2Warning)
        return 1;
    if (!(schedule = fopen(argv[4], "r"))) return 2;
    for (;;) {
        if (get_real(c, outs, (size_t)n_out, values) != fmi2OK) return 1;
        for (k = 0; k < n_out; k++) printf(k ? " %.17g" : "%.17g", values[k]);
        printf("\n");
        if (fscanf(schedule, "%d %lf %lf", &command, &ground, &h) != 3) break;
        if (set_integer(c, &vr_command, 1, &command) != fmi2OK || set_real(c, &vr_ground, 1, &ground) != fmi2OK) return 1;
        if (do_step(c, t, h, fmi2True) != fmi2OK) {
            printf("discard\n");
            break;
        }
        t += h;
    }
    fclose(schedule);
    terminate(c);
    free_instance(c);
    return 0;
}
