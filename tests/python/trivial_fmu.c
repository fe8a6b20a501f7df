/* A trivial FMI 2.0 co-simulation FMU for tests/python/bench_fmu.py: every function returns at
 * once (fmi2DoStep does nothing, fmi2GetReal writes zeros), so timing it through FMPy measures
 * FMPy's own cost per call, the overhead any FMU step pays. */
#include <stddef.h>
#include <string.h>

typedef void *C;
typedef unsigned int VR;
static int instance;

const char *fmi2GetTypesPlatform(void) { return "default"; }
const char *fmi2GetVersion(void) { return "2.0"; }
C fmi2Instantiate(const char *n, int t, const char *g, const char *r, const void *f, int v, int l) {
  (void)n; (void)t; (void)g; (void)r; (void)f; (void)v; (void)l;
  return &instance;
}
void fmi2FreeInstance(C c) { (void)c; }
int fmi2SetDebugLogging(C c, int l, size_t n, const char *const *k) { (void)c; (void)l; (void)n; (void)k; return 0; }
int fmi2SetupExperiment(C c, int td, double t, double s, int sd, double st) { (void)c; (void)td; (void)t; (void)s; (void)sd; (void)st; return 0; }
int fmi2EnterInitializationMode(C c) { (void)c; return 0; }
int fmi2ExitInitializationMode(C c) { (void)c; return 0; }
int fmi2Terminate(C c) { (void)c; return 0; }
int fmi2Reset(C c) { (void)c; return 0; }
int fmi2GetReal(C c, const VR *vr, size_t n, double *v) { (void)c; (void)vr; memset(v, 0, n * sizeof *v); return 0; }
int fmi2GetInteger(C c, const VR *vr, size_t n, int *v) { (void)c; (void)vr; memset(v, 0, n * sizeof *v); return 0; }
int fmi2GetBoolean(C c, const VR *vr, size_t n, int *v) { (void)c; (void)vr; memset(v, 0, n * sizeof *v); return 0; }
int fmi2GetString(C c, const VR *vr, size_t n, const char **v) { (void)c; (void)vr; (void)n; (void)v; return 0; }
int fmi2SetReal(C c, const VR *vr, size_t n, const double *v) { (void)c; (void)vr; (void)n; (void)v; return 0; }
int fmi2SetInteger(C c, const VR *vr, size_t n, const int *v) { (void)c; (void)vr; (void)n; (void)v; return 0; }
int fmi2SetBoolean(C c, const VR *vr, size_t n, const int *v) { (void)c; (void)vr; (void)n; (void)v; return 0; }
int fmi2SetString(C c, const VR *vr, size_t n, const char *const *v) { (void)c; (void)vr; (void)n; (void)v; return 0; }
int fmi2GetFMUstate(C c, void **s) { (void)c; (void)s; return 3; }
int fmi2SetFMUstate(C c, void *s) { (void)c; (void)s; return 3; }
int fmi2FreeFMUstate(C c, void **s) { (void)c; (void)s; return 3; }
int fmi2SerializedFMUstateSize(C c, void *s, size_t *n) { (void)c; (void)s; (void)n; return 3; }
int fmi2SerializeFMUstate(C c, void *s, char *b, size_t n) { (void)c; (void)s; (void)b; (void)n; return 3; }
int fmi2DeSerializeFMUstate(C c, const char *b, size_t n, void **s) { (void)c; (void)b; (void)n; (void)s; return 3; }
int fmi2GetDirectionalDerivative(C c, const VR *u, size_t nu, const VR *k, size_t nk, const double *dk, double *du) { (void)c; (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du; return 3; }
int fmi2SetRealInputDerivatives(C c, const VR *vr, size_t n, const int *o, const double *v) { (void)c; (void)vr; (void)n; (void)o; (void)v; return 3; }
int fmi2GetRealOutputDerivatives(C c, const VR *vr, size_t n, const int *o, double *v) { (void)c; (void)vr; (void)n; (void)o; (void)v; return 3; }
int fmi2DoStep(C c, double t, double h, int p) { (void)c; (void)t; (void)h; (void)p; return 0; }
int fmi2CancelStep(C c) { (void)c; return 3; }
int fmi2GetStatus(C c, int k, int *v) { (void)c; (void)k; (void)v; return 2; }
int fmi2GetRealStatus(C c, int k, double *v) { (void)c; (void)k; (void)v; return 2; }
int fmi2GetIntegerStatus(C c, int k, int *v) { (void)c; (void)k; (void)v; return 2; }
int fmi2GetBooleanStatus(C c, int k, int *v) { (void)c; (void)k; (void)v; return 2; }
int fmi2GetStringStatus(C c, int k, const char **v) { (void)c; (void)k; (void)v; return 2; }
