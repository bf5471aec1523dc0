component refgov "refgov reference governor in front of LinuxCNC's pid: reshapes pid.N.command so the pid's output keeps its limit";

description """
Reads a refgov design bundle (written by `python -m refgov.linuxcnc design`, which designs the
governor for LinuxCNC's pid with its gains and the stage) at load time and, every servo
period, makes one call to refgov_step: nothing in the thread function allocates, blocks or
touches a file.

The governor's state is x = [position, velocity, pid state]. The pid state is read from the
pid's own pins where LinuxCNC exports them (errorI, commandD, commandDD: load the pid with
debug=1) and otherwise kept here: the command this component wrote and the feedback it read
the period before, which are exactly the pid's prev_cmd and prev_fb when command-out drives
pid.N.command, position is the signal on pid.N.feedback and refgov.N runs right before
pid.N.do-pid-calcs in the same thread. The layout follows the bundle's state length n:
n = 4: [position, velocity, errorI, prev_cmd - prev_fb] (plain PID: no FF1..FF3, and
error-previous-target off); n = 5..7: [position, velocity, errorI, prev_cmd, prev_fb,
commandD, commandDD] (the first n).

On a step error (a non-finite input, a wrong length) command-out is the governor's held safe
reference, status is negative (minus the refgov_status code) and guarantee is 2.
""";

pin in float command_in "The commanded position r* [m]";
pin out float command_out "The governed reference r, to pid.N.command [m]";
pin in float position "Stage position, the signal on pid.N.feedback [m]";
pin in float velocity "Stage velocity (state estimate) [m/s]";
pin in float pid_error_i "From pid.N.errorI (load pid with debug=1)";
pin in float pid_command_d "From pid.N.commandD (only for bundles with n >= 6)";
pin in float pid_command_dd "From pid.N.commandDD (only for bundles with n = 7)";
pin out s32 status_ "Governor status: 0 admissible, 1 fallback, 2 invalid input, 3 inadmissible; negative: minus a refgov_status error code";
pin out s32 guarantee_ "What the applied reference guarantees: 0 all future samples, 1 the current sample, 2 nothing";
pin out float alpha_ "Blend factor of the scalar governor";
pin out float r_opt_ "Unconstrained MPC reference [m]";
pin out s32 state_len "n, the governor's state length (from the bundle)";

option extra_setup yes;
option extra_cleanup yes;
option data internal;

// Pins named like refgov_decision's fields carry a trailing underscore (halcompile drops it
// from the HAL name) so that their macros do not rewrite d.status, d.alpha...
function _ "One governor step (refgov_step); run it right before pid.N.do-pid-calcs";
license "Dual MIT/GPL";
author "refgov";
;;

#include <stdio.h>
#include <stdlib.h>
#include "refgov.h"

#define REFGOV_MAX_INSTANCES 16
#define REFGOV_MAX_STATE 7

static char *bundle[REFGOV_MAX_INSTANCES] = {0,};
RTAPI_MP_ARRAY_STRING(bundle, REFGOV_MAX_INSTANCES, "design bundle file per instance (read at load time)");

typedef struct {
    refgov_governor *gov;
    size_t n;
    double prev_cmd;
    double prev_fb;
} internal;

static int instance_count = 0;

/* Reads the whole file into a malloc'd buffer (load time only). */
static unsigned char *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    unsigned char *buf = NULL;
    long size;
    if (f == NULL) return NULL;
    if (fseek(f, 0, SEEK_END) == 0 && (size = ftell(f)) > 0 && fseek(f, 0, SEEK_SET) == 0) {
        buf = malloc((size_t)size);
        if (buf != NULL && fread(buf, 1, (size_t)size, f) != (size_t)size) {
            free(buf);
            buf = NULL;
        }
        *len = (size_t)size;
    }
    fclose(f);
    return buf;
}

EXTRA_SETUP() {
    int index = instance_count++;
    const char *path;
    unsigned char *bytes;
    size_t len = 0;
    refgov_status st;
    (void)extra_arg;
    data.gov = NULL;
    data.prev_cmd = 0.0;
    data.prev_fb = 0.0;
    if (refgov_check_abi(REFGOV_ABI_VERSION) != REFGOV_OK) {
        rtapi_print_msg(RTAPI_MSG_ERR, "refgov: library ABI %u, header ABI %u\n",
                        (unsigned)refgov_abi_version(), (unsigned)REFGOV_ABI_VERSION);
        return -EINVAL;
    }
    path = index < REFGOV_MAX_INSTANCES ? bundle[index] : NULL;
    if (path == NULL || path[0] == '\0') {
        rtapi_print_msg(RTAPI_MSG_ERR, "refgov: %s: no bundle file (loadrt refgov bundle=FILE)\n",
                        prefix);
        return -EINVAL;
    }
    bytes = read_file(path, &len);
    if (bytes == NULL) {
        rtapi_print_msg(RTAPI_MSG_ERR, "refgov: %s: cannot read bundle file '%s'\n", prefix, path);
        return -EINVAL;
    }
    st = refgov_open(bytes, len, &data.gov);
    free(bytes);
    if (st != REFGOV_OK) {
        rtapi_print_msg(RTAPI_MSG_ERR, "refgov: %s: bundle '%s': %s\n", prefix, path,
                        refgov_status_str(st));
        data.gov = NULL;
        return -EINVAL;
    }
    data.n = refgov_state_len(data.gov);
    if (data.n < 4 || data.n > REFGOV_MAX_STATE) {
        rtapi_print_msg(RTAPI_MSG_ERR,
                        "refgov: %s: bundle '%s' has state length %lu; the pid layouts are 4..7"
                        " (design it with python -m refgov.linuxcnc design)\n",
                        prefix, path, (unsigned long)data.n);
        refgov_close(data.gov);
        data.gov = NULL;
        return -EINVAL;
    }
    /* The pins do not exist yet here (halcompile exports them after extra_setup). */
    rtapi_print_msg(RTAPI_MSG_INFO, "refgov: %s: design %s, n = %lu\n", prefix,
                    refgov_design_id(data.gov), (unsigned long)data.n);
    return 0;
}

EXTRA_CLEANUP() {
    /* EXTRA_CLEANUP runs once for the module: close every instance's governor. */
    struct __comp_state *inst;
    for (inst = __comp_first_inst; inst != NULL; inst = inst->_next) {
        internal *d = (internal *)inst->_data;
        if (d->gov != NULL) {
            refgov_close(d->gov);
            d->gov = NULL;
        }
    }
}

FUNCTION(_) {
    double x[REFGOV_MAX_STATE];
    refgov_decision d;
    refgov_status st;
    (void)period;
    x[0] = position;
    x[1] = velocity;
    x[2] = pid_error_i;
    if (data.n == 4) {
        x[3] = data.prev_cmd - data.prev_fb;
    } else {
        x[3] = data.prev_cmd;
        x[4] = data.prev_fb;
        x[5] = pid_command_d;
        x[6] = pid_command_dd;
    }
    st = refgov_step(data.gov, x, data.n, command_in, &d);
    if (st == REFGOV_OK) {
        command_out = d.r;
        status_ = d.status;
        guarantee_ = d.guarantee;
        alpha_ = d.alpha;
        r_opt_ = d.r_opt;
    } else if (st == REFGOV_ERR_LENGTH || st == REFGOV_ERR_INVALID_INPUT) {
        /* d holds the governor's held safe reference. */
        command_out = d.r;
        status_ = -st;
        guarantee_ = 2;
    } else {
        command_out = data.prev_cmd;
        status_ = -st;
        guarantee_ = 2;
    }
    data.prev_cmd = command_out;
    data.prev_fb = position;
    state_len = (rtapi_s32)data.n;
}
