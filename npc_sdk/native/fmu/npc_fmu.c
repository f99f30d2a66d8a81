/* The character controller as an FMI 2.0 co-simulation FMU on the native core: no Python.
 * Its variables and value references are those of the pythonfmu FMU (spec/fmu.md), taken from that
 * FMU's model description into fmu_variables.h when `npc-sdk export-fmu --native` builds it; the
 * contract (controller parameter defaults, commands, animation graph) is resources/contract.json. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "controller.h"
#include "fmu_variables.h"

static const int PARAM_VR[P_COUNT] = {VR_tick,       VR_walk_speed,  VR_turn_rate,          VR_gravity,
                                      VR_jump_height, VR_jump_forward_height, VR_jump_forward_speed,
                                      VR_step_height, VR_ground_snap, VR_body_radius, VR_body_height,
                                      VR_eye_height};

typedef struct {
    ctl_model model;
    ctl_state state;
    double params[P_COUNT];
    double pose0[4];
    int command;
    double ground;
    int initialized, has_time;
    int refused; /* the last fmi2DoStep returned fmi2Discard: fmi2Terminated says so */
    double next_time;
    fmi2CallbackFunctions cb;
    char name[128];
} npc_fmu;

static void say(npc_fmu *f, fmi2Status status, const char *category, const char *fmt, ...) {
    char message[512];
    va_list ap;
    if (!f->cb.logger) return;
    va_start(ap, fmt);
    vsnprintf(message, sizeof message, fmt, ap);
    va_end(ap);
    f->cb.logger(f->cb.componentEnvironment, f->name, status, category, "%s", message);
}

/* "file:///a%20b/resources" (or file:/..., file://localhost/...) to "/a b/resources/contract.json";
   on Windows "file:///C:/a/resources" to "C:/a/resources/contract.json" */
static int contract_path(const char *uri, char *out, size_t size) {
    const char *p = uri;
    size_t k = 0;
    if (!uri) return -1;
    if (strncmp(p, "file://localhost/", 17) == 0) p += 16;
    else if (strncmp(p, "file:///", 8) == 0) p += 7;
    else if (strncmp(p, "file:/", 6) == 0) p += 5;
#ifdef _WIN32
    if (p[0] == '/' && p[1] && p[2] == ':') p++; /* file:///C:/dir is C:/dir */
#endif
    for (; *p && k + 1 < size; p++) {
        if (p[0] == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            out[k++] = (char)strtol(hex, NULL, 16);
            p += 2;
        } else {
            out[k++] = *p;
        }
    }
    if (k > 0 && out[k - 1] == '/') k--;
    if (k + 15 >= size) return -1;
    memcpy(out + k, "/contract.json", 15);
    return 0;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    (void)c, (void)on, (void)n, (void)categories;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean logging) {
    npc_fmu *f;
    char path[4096], error[512];
    char *text;
    json_value doc;
    checker c;
    int i;
    (void)visible, (void)logging;
    if (!(f = calloc(1, sizeof *f))) return NULL;
    if (functions) f->cb = *functions;
    snprintf(f->name, sizeof f->name, "%s", name ? name : "npc");
    if (type != fmi2CoSimulation) {
        say(f, fmi2Error, "logStatusError", "this FMU is for co-simulation only");
        goto fail;
    }
    if (!guid || strcmp(guid, NPC_FMU_GUID) != 0) {
        say(f, fmi2Error, "logStatusError", "GUID %s is not this FMU's %s", guid ? guid : "(null)", NPC_FMU_GUID);
        goto fail;
    }
    if (contract_path(resources, path, sizeof path) || !(text = json_read_file(path, NULL))) {
        say(f, fmi2Error, "logStatusError", "cannot read %s", resources ? path : "(no resource location)");
        goto fail;
    }
    c.error = error;
    c.error_size = sizeof error;
    if (json_parse(text, strlen(text), &doc, error, sizeof error)) {
        free(text);
        say(f, fmi2Error, "logStatusError", "%s: %s", path, error);
        goto fail;
    }
    free(text);
    if (ctl_model_load(&c, &doc, &f->model)) {
        json_free(&doc);
        say(f, fmi2Error, "logStatusError", "%s: %s", path, error);
        goto fail;
    }
    json_free(&doc);
    for (i = 0; i < P_COUNT; i++) f->params[i] = f->model.params[i];
    f->command = NPC_RT_NO_COMMAND;
    ctl_reset(&f->state, &f->model, 0.0, 0.0, 0.0, 0.0);
    return f;
fail:
    free(f);
    return NULL;
}

void fmi2FreeInstance(fmi2Component c) {
    npc_fmu *f = c;
    if (!f) return;
    ctl_model_free(&f->model);
    free(f);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolerance_defined, fmi2Real tolerance, fmi2Real start,
                               fmi2Boolean stop_defined, fmi2Real stop) {
    (void)c, (void)tolerance_defined, (void)tolerance, (void)start, (void)stop_defined, (void)stop;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return c ? fmi2OK : fmi2Error; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    npc_fmu *f = c;
    char error[256];
    int i;
    if (!f) return fmi2Error;
    if (ctl_model_set_params(&f->model, f->params, error, sizeof error)) {
        say(f, fmi2Error, "logStatusError", "bad parameters: %s", error);
        return fmi2Error;
    }
    for (i = 0; i < 4; i++) {
        if (!isfinite(f->pose0[i]) || fabs(f->pose0[i]) > NPC_RT_MAX_COORDINATE) {
            say(f, fmi2Error, "logStatusError", "bad parameters: the initial pose is not finite or lies beyond 1e6");
            return fmi2Error;
        }
    }
    ctl_reset(&f->state, &f->model, f->pose0[0], f->pose0[1], f->pose0[2], f->pose0[3]);
    f->initialized = 1;
    f->has_time = 0;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { return c ? fmi2OK : fmi2Error; }

fmi2Status fmi2Reset(fmi2Component c) {
    npc_fmu *f = c;
    int i;
    if (!f) return fmi2Error;
    for (i = 0; i < P_COUNT; i++) f->params[i] = f->model.params[i];
    f->initialized = f->has_time = f->refused = 0;
    f->command = NPC_RT_NO_COMMAND;
    f->ground = 0.0;
    ctl_reset(&f->state, &f->model, f->pose0[0], f->pose0[1], f->pose0[2], f->pose0[3]);
    return fmi2OK;
}

static int real_of(npc_fmu *f, fmi2ValueReference vr, double *out) {
    const ctl_state *s = &f->state;
    int i;
    for (i = 0; i < P_COUNT; i++)
        if (vr == (fmi2ValueReference)PARAM_VR[i]) return *out = f->params[i], 0;
    switch (vr) {
    case VR_x0: *out = f->pose0[0]; return 0;
    case VR_y0: *out = f->pose0[1]; return 0;
    case VR_z0: *out = f->pose0[2]; return 0;
    case VR_yaw0: *out = f->pose0[3]; return 0;
    case VR_ground_height: *out = f->ground; return 0;
    case VR_x: *out = s->x; return 0;
    case VR_y: *out = s->y; return 0;
    case VR_z: *out = s->z; return 0;
    case VR_yaw: *out = s->yaw; return 0;
    case VR_vx: *out = s->vx; return 0;
    case VR_vy: *out = s->vy; return 0;
    case VR_vz: *out = s->vz; return 0;
    case VR_height: *out = s->z; return 0;
    case VR_anim_time: *out = anim_player_normalized_time(&s->player); return 0;
    default: return -1;
    }
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    npc_fmu *f = c;
    size_t k;
    if (!f || (n && (!vr || !value))) return fmi2Error;
    for (k = 0; k < n; k++) {
        if (real_of(f, vr[k], &value[k])) {
            say(f, fmi2Error, "logStatusError", "fmi2GetReal: no Real variable with value reference %u", vr[k]);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    npc_fmu *f = c;
    size_t k;
    if (!f || (n && (!vr || !value))) return fmi2Error;
    for (k = 0; k < n; k++) {
        switch (vr[k]) {
        case VR_command: value[k] = f->command; break;
        case VR_grounded: value[k] = f->state.grounded; break;
        case VR_anim_state: value[k] = f->state.player.state; break;
        case VR_accepted_command: value[k] = f->state.accepted_command; break;
        default:
            say(f, fmi2Error, "logStatusError", "fmi2GetInteger: no Integer variable with value reference %u", vr[k]);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    npc_fmu *f = c;
    size_t k;
    int i;
    if (!f || (n && (!vr || !value))) return fmi2Error;
    for (k = 0; k < n; k++) { /* every reference is checked before any value is taken */
        int known = vr[k] == VR_ground_height || vr[k] == VR_x0 || vr[k] == VR_y0 || vr[k] == VR_z0 || vr[k] == VR_yaw0;
        for (i = 0; i < P_COUNT; i++) known |= vr[k] == (fmi2ValueReference)PARAM_VR[i];
        if (!known) {
            say(f, fmi2Error, "logStatusError", "fmi2SetReal: value reference %u is not a Real parameter or input", vr[k]);
            return fmi2Error;
        }
        if (vr[k] != VR_ground_height && f->initialized) {
            say(f, fmi2Error, "logStatusError", "fmi2SetReal: parameter %u is fixed after initialization", vr[k]);
            return fmi2Error;
        }
    }
    for (k = 0; k < n; k++) {
        for (i = 0; i < P_COUNT; i++)
            if (vr[k] == (fmi2ValueReference)PARAM_VR[i]) f->params[i] = value[k];
        if (vr[k] == VR_x0) f->pose0[0] = value[k];
        if (vr[k] == VR_y0) f->pose0[1] = value[k];
        if (vr[k] == VR_z0) f->pose0[2] = value[k];
        if (vr[k] == VR_yaw0) f->pose0[3] = value[k];
        if (vr[k] == VR_ground_height) f->ground = value[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]) {
    npc_fmu *f = c;
    size_t k;
    if (!f || (n && (!vr || !value))) return fmi2Error;
    for (k = 0; k < n; k++) {
        if (vr[k] != VR_command) {
            say(f, fmi2Error, "logStatusError", "fmi2SetInteger: value reference %u is not an Integer input", vr[k]);
            return fmi2Error;
        }
    }
    for (k = 0; k < n; k++) f->command = value[k];
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    (void)vr, (void)value;
    return c && n == 0 ? fmi2OK : fmi2Error; /* the FMU has no Boolean variables */
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) {
    (void)vr, (void)value;
    return c && n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    (void)vr, (void)value;
    return c && n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    (void)vr, (void)value;
    return c && n == 0 ? fmi2OK : fmi2Error;
}

static fmi2Status do_step(npc_fmu *f, fmi2Real t, fmi2Real h) {
    if (!f->initialized) {
        say(f, fmi2Error, "logStatusError", "do_step before initialization");
        return fmi2Discard;
    }
    if (!(isfinite(t) && isfinite(h) && h > 0.0)) {
        say(f, fmi2Error, "logStatusError", "step at t = %g of %g s: expected a finite time and a step > 0", t, h);
        return fmi2Discard;
    }
    if (f->has_time && fabs(t - f->next_time) > 1e-9 * (fabs(t) > 1.0 ? fabs(t) : 1.0)) {
        say(f, fmi2Error, "logStatusError",
            "step at t = %.17g s, but the last step ended at %.17g s: the time may not run backwards or jump", t,
            f->next_time);
        return fmi2Discard;
    }
    if (f->command < NPC_RT_NO_COMMAND || f->command >= CTL_NUM_COMMANDS) {
        say(f, fmi2Error, "logStatusError", "input command is %d: expected -1..5", f->command);
        return fmi2Discard;
    }
    if (!isfinite(f->ground) || fabs(f->ground) > NPC_RT_MAX_COORDINATE) {
        say(f, fmi2Error, "logStatusError", "input ground_height is %g: expected a finite height within 1e6 m", f->ground);
        return fmi2Discard;
    }
    if (h > 1.0) {
        say(f, fmi2Error, "logStatusError", "dt is %g, expected a number of seconds in (0, 1]", h);
        return fmi2Discard;
    }
    ctl_step(&f->state, f->command, f->ground, h);
    f->next_time = t + h;
    f->has_time = 1;
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior) {
    npc_fmu *f = c;
    fmi2Status status;
    (void)no_set_prior;
    if (!f) return fmi2Error;
    status = do_step(f, t, h);
    f->refused = status == fmi2Discard;
    return status;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    (void)c; /* steps are synchronous: there is nothing to cancel */
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c, (void)s, (void)value;
    return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    npc_fmu *f = c;
    if (f && s == fmi2LastSuccessfulTime && value) {
        *value = f->next_time;
        return fmi2OK;
    }
    return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c, (void)s, (void)value;
    return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    /* FMI 2.0, 4.2.3: after fmi2DoStep returned fmi2Discard, fmi2Terminated says whether the slave
       wants the simulation to end. A refused step is an input only the master can correct, so the slave
       asks to end, as the pythonfmu FMU does: a master stops at the last good step instead of failing. */
    npc_fmu *f = c;
    if (f && s == fmi2Terminated && value) {
        *value = f->refused ? fmi2True : fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c, (void)s, (void)value;
    return fmi2Discard;
}

/* Not supported by this FMU (the model description says so): each returns fmi2Error. */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)c, (void)vr, (void)n, (void)order, (void)value;
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)c, (void)vr, (void)n, (void)order, (void)value;
    return fmi2Error;
}
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)c, (void)state;
    return fmi2Error;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    (void)c, (void)state;
    return fmi2Error;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)c, (void)state;
    return fmi2Error;
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)c, (void)state, (void)size;
    return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    (void)c, (void)state, (void)bytes, (void)size;
    return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    (void)c, (void)bytes, (void)size, (void)state;
    return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference unknown[], size_t nu,
                                        const fmi2ValueReference known[], size_t nk, const fmi2Real dv_known[],
                                        fmi2Real dv_unknown[]) {
    (void)c, (void)unknown, (void)nu, (void)known, (void)nk, (void)dv_known, (void)dv_unknown;
    return fmi2Error;
}
