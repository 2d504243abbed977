/* A minimal non-Python FMI 2.0 co-simulation host, for tests/test_fmu.py.

   host UNZIPPED_FMU_DIR MODEL_IDENTIFIER GUID T VR_OUT1 VR_OUT2

   Loads binaries/linux64/<MODEL_IDENTIFIER>.so, instantiates with debug logging on, steps from 0 to
   T by 0.01 with the default parameters, prints both outputs with 17 digits, then "done". */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status s, fmi2String cat, fmi2String msg,
                   ...) {
    printf("[log %d %s] %s\n", s, cat, msg);
}
#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); if (!name) { printf("missing %s\n", #name); return 1; }
int main(int argc, char **argv) {
    setvbuf(stdout, NULL, _IONBF, 0); /* pythonfmu 0.7.0 may crash at exit: print as we go */
    if (argc != 7) { printf("usage: host DIR MODEL_IDENTIFIER GUID T VR1 VR2\n"); return 2; }
    const char *dir = argv[1], *model = argv[2], *guid = argv[3]; double T = atof(argv[4]);
    char path[4096], uri[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, model);
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { printf("dlopen: %s\n", dlerror()); return 1; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode) LOAD(fmi2ExitInitializationMode)
    LOAD(fmi2DoStep) LOAD(fmi2GetReal) LOAD(fmi2Terminate) LOAD(fmi2FreeInstance)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("c-host", fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2True);
    if (!c) { printf("instantiate failed\n"); return 1; }
    fmi2SetupExperiment(c, fmi2False, 0, 0.0, fmi2False, 0);
    fmi2EnterInitializationMode(c);
    fmi2Status st = fmi2ExitInitializationMode(c);
    printf("exit init status %d\n", st);
    int n = (int)(T / 0.01 + 0.5);
    for (int k = 0; k < n; k++) { st = fmi2DoStep(c, k * 0.01, 0.01, fmi2True); if (st != fmi2OK) { printf("step %d status %d\n", k, st); break; } }
    fmi2ValueReference vr[2] = {(fmi2ValueReference)atoi(argv[5]), (fmi2ValueReference)atoi(argv[6])};
    fmi2Real v[2];
    fmi2GetReal(c, vr, 2, v);
    printf("outputs %.17g %.17g\n", v[0], v[1]);
    fmi2Terminate(c); fmi2FreeInstance(c);
    printf("done\n");
    return 0;
}
