/* ---- FMI 2.0 interface of the flexible arm (model exchange and co-simulation) ----
 *
 * Appended by flexcontrol.export.fmu to the generated model code (CasADi functions fc_ode,
 * fc_out, fc_mass) and the simulator's integrator driver (flexcontrol/sim/driver.c: fc_opts,
 * fc_run, fc_begin, fc_interval), after these constants have been defined:
 *   FC_GUID, FC_NQ, FC_NX, FC_NY, FC_N1, FC_NPHI, FC_MAX_DEFL, FC_PHIE[], FC_LEN[2], FC_X0[FC_NX],
 *   FC_<F>_SZ_ARG/RES/IW/W for F in ODE, OUT, MASS.
 *
 * Value references (Real): states x = (q, qd) 0..NX-1, their derivatives NX..2NX-1, inputs
 * tau1, tau2 at 2NX, 2NX+1, outputs from 2NX+2 (FC_NY of them), then the parameters rtol, atol,
 * max_deflection. Integer: 0 integrator (1 DOP853, 2 RK4), 1 rk4_substeps.
 */
#include <stdio.h>
#include <stdlib.h>
#include <stdarg.h>

#define FC_NU 2
#define FC_VR_DER FC_NX
#define FC_VR_U (2 * FC_NX)
#define FC_VR_Y (2 * FC_NX + FC_NU)
#define FC_VR_P (FC_VR_Y + FC_NY)
#define FC_NRP 3
#define FC_NIP 2

enum { FC_INSTANTIATED, FC_INIT, FC_RUN, FC_TERMINATED, FC_FAILED };

typedef struct {            /* everything that makes the FMU state (copied by Get/SetFMUstate) */
  double time, x[FC_NX], u[FC_NU];
  double rtol, atol, max_defl, h, t_last_ok;
  int integrator, substeps, phase, h_set, terminated;
} fc_data;

typedef struct {
  fc_data d;
  const fmi2CallbackFunctions* cb;
  char name[128];
  fmi2Type type;
  int logging;
} fc_inst;

static void fc_log(fc_inst* c, fmi2Status st, const char* cat, const char* fmt, ...) {
  char buf[512];
  va_list ap;
  if (!c || !c->cb || !c->cb->logger) return;
  if (st == fmi2OK && !c->logging) return;
  va_start(ap, fmt);
  vsnprintf(buf, sizeof(buf), fmt, ap);
  va_end(ap);
  c->cb->logger(c->cb->componentEnvironment, c->name, st, cat, "%s", buf);
}

static fmi2Status fc_fail(fc_inst* c, const char* cat, const char* msg) {
  c->d.phase = FC_FAILED;
  fc_log(c, fmi2Error, cat, "%s", msg);
  return fmi2Error;
}

/* ---- model functions: CasADi calls with work arrays on the stack (re-entrant) ---- */
#define FC_CALL(fn, F, in0, in1, out0) do { \
    const casadi_real* arg_[FC_##F##_SZ_ARG + 1]; casadi_real* res_[FC_##F##_SZ_RES + 1]; \
    casadi_int iw_[FC_##F##_SZ_IW + 1]; casadi_real w_[FC_##F##_SZ_W + 1]; \
    arg_[0] = (in0); arg_[1] = (in1); res_[0] = (out0); \
    return fn(arg_, res_, iw_, w_, 0); } while (0)

static int fc_ode_fn(const double* x, const double* u, const double* p, double* xdot) { (void)p; FC_CALL(fc_ode, ODE, x, u, xdot); }
static int fc_mass_fn(const double* q, const double* p, double* B) { (void)p; FC_CALL(fc_mass, MASS, q, 0, B); }
static int fc_out_fn(const double* x, double* y) { FC_CALL(fc_out, OUT, x, 0, y); }

/* smallest eigenvalue of the symmetric n x n matrix A (destroyed), cyclic Jacobi */
static double fc_min_eig(double* A, int n) {
  int sweep, p, q, k;
  double m;
  for (k = 0; k < n * n; ++k) if (!isfinite(A[k])) return NAN;
  for (sweep = 0; sweep < 60; ++sweep) {
    double off = 0.0;
    for (p = 0; p < n; ++p) for (q = p + 1; q < n; ++q) off += A[p * n + q] * A[p * n + q];
    if (off < 1e-30) break;
    for (p = 0; p < n; ++p) for (q = p + 1; q < n; ++q) {
      double apq = A[p * n + q], th, t, cs, sn;
      if (apq == 0.0) continue;
      th = (A[q * n + q] - A[p * n + p]) / (2.0 * apq);
      t = (th >= 0 ? 1.0 : -1.0) / (fabs(th) + sqrt(th * th + 1.0));
      cs = 1.0 / sqrt(t * t + 1.0); sn = t * cs;
      for (k = 0; k < n; ++k) {        /* A <- A J */
        double akp = A[k * n + p], akq = A[k * n + q];
        A[k * n + p] = cs * akp - sn * akq; A[k * n + q] = sn * akp + cs * akq;
      }
      for (k = 0; k < n; ++k) {        /* A <- J^T A */
        double apk = A[p * n + k], aqk = A[q * n + k];
        A[p * n + k] = cs * apk - sn * aqk; A[q * n + k] = sn * apk + cs * aqk;
      }
    }
  }
  m = A[0];
  for (k = 1; k < n; ++k) if (A[k * n + k] < m) m = A[k * n + k];
  return m;
}

static void fc_deflections(const double* x, double* w) {
  int i;
  w[0] = 0.0; w[1] = 0.0;
  for (i = 0; i < FC_N1; ++i) w[0] += FC_PHIE[i] * x[2 + i];
  for (i = FC_N1; i < FC_NPHI; ++i) w[1] += FC_PHIE[i] * x[2 + i];
}

static void fc_set_opts(const fc_inst* c, fc_opts* o) {
  int i;
  memset(o, 0, sizeof(*o));
  o->rtol = c->d.rtol; o->atol = c->d.atol;
  o->h0 = 1e-3; o->hmax = 1e300; o->hmin = 1e-14; o->max_steps = 10000000L;
  o->nx = FC_NX; o->nq = FC_NQ; o->n1 = FC_N1;
  o->method = c->d.integrator == 2 ? 1 : 0;
  o->substeps = c->d.substeps;
  o->defl_lim[0] = c->d.max_defl * FC_LEN[0]; o->defl_lim[1] = c->d.max_defl * FC_LEN[1];
  for (i = 0; i < FC_NPHI; ++i) o->phie[i] = FC_PHIE[i];
  o->ode = fc_ode_fn; o->mass = fc_mass_fn;
}

/* The driver's validity check of one state (finite, deflections, B(q) positive definite). */
static int fc_state_status(const fc_inst* c, const double* x) {
  fc_opts o;
  fc_run r;
  double tg[1], X[FC_NX], U[2] = {0.0, 0.0};
  fc_set_opts(c, &o);
  memset(&r, 0, sizeof(r));
  tg[0] = c->d.time;
  memcpy(X, x, sizeof(X));
  r.o = &o; r.n_out = 1; r.tgrid = tg; r.X = X; r.U = U;
  return fc_begin(&r);
}

/* smallest eigenvalues of B(q) and of its diagonally scaled form S B S (S = diag(B)^-1/2), which
 * the driver tests against FC_PD_TOL */
static void fc_min_eigs(const double* x, double* lmin, double* lscaled) {
  double B[FC_NQ * FC_NQ], sc[FC_NQ];
  int i, j;
  *lmin = NAN; *lscaled = NAN;
  if (fc_mass_fn(x, 0, B)) return;
  for (i = 0; i < FC_NQ; ++i) sc[i] = B[i * FC_NQ + i] > 0.0 ? 1.0 / sqrt(B[i * FC_NQ + i]) : NAN;
  {
    double A[FC_NQ * FC_NQ];
    memcpy(A, B, sizeof(A));
    *lmin = fc_min_eig(A, FC_NQ);
  }
  for (i = 0; i < FC_NQ; ++i) for (j = 0; j < FC_NQ; ++j) B[i * FC_NQ + j] *= sc[i] * sc[j];
  *lscaled = fc_min_eig(B, FC_NQ);
}

/* Report why the state x at time t is not (or no longer) integrable; st is the driver status. */
static fmi2Status fc_breakdown(fc_inst* c, int st, const double* x, double t) {
  char msg[520], eig[120];
  double w[2], lmin = NAN, lsc = NAN, lim[2];
  int i, finite = 1;
  for (i = 0; i < FC_NX; ++i) if (!isfinite(x[i])) finite = 0;
  fc_deflections(x, w);
  lim[0] = c->d.max_defl * FC_LEN[0]; lim[1] = c->d.max_defl * FC_LEN[1];
  if (finite) fc_min_eigs(x, &lmin, &lsc);
  snprintf(eig, sizeof(eig), "smallest eigenvalue of B(q) %.4g (diagonally scaled %.4g, limit %g)", lmin, lsc, FC_PD_TOL);
  if (st == FC_DEFLECTION) {
    int k = fabs(w[0]) / lim[0] >= fabs(w[1]) / lim[1] ? 0 : 1;
    snprintf(msg, sizeof(msg), "model-invalid: at t = %.9g s the tip deflection of link %d is %.6g m, above "
             "max_deflection x its length (%.6g m); %s", t, k + 1, w[k], lim[k], eig);
  } else if (st == FC_NOT_PD || st == FC_NONFINITE) {
    snprintf(msg, sizeof(msg), "model-invalid: at t = %.9g s %s; %s; tip deflections %.6g m, %.6g m", t,
             st == FC_NONFINITE ? "the state became non-finite" : "B(q) is not positive definite", eig, w[0], w[1]);
  } else {
    const char* what = st == FC_MAXSTEPS ? "max-steps: the step budget ran out"
                     : st == FC_STEPSIZE ? "step-size: the step size fell below its minimum"
                     : st == FC_BAD_TORQUE ? "input-invalid: a torque input is not finite"
                     : "model-error: the model evaluation failed";
    snprintf(msg, sizeof(msg), "%s at t = %.9g s; %s; tip deflections %.6g m, %.6g m", what, t, eig, w[0], w[1]);
  }
  return fc_fail(c, "logStatusError", msg);
}

/* ---- inquiry, instantiation, setup ---- */
const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean on, size_t n, const fmi2String cats[]) {
  (void)n; (void)cats;
  ((fc_inst*)comp)->logging = on ? 1 : 0;
  return fmi2OK;
}

static void fc_defaults(fc_inst* c) {
  memset(&c->d, 0, sizeof(c->d));
  memcpy(c->d.x, FC_X0, sizeof(c->d.x));
  c->d.rtol = 1e-8; c->d.atol = 1e-10; c->d.max_defl = FC_MAX_DEFL;
  c->d.integrator = 1; c->d.substeps = 4; c->d.phase = FC_INSTANTIATED;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions* cb, fmi2Boolean visible, fmi2Boolean logging) {
  fc_inst* c;
  (void)location; (void)visible;
  if (!cb || !guid || strcmp(guid, FC_GUID) != 0) {
    if (cb && cb->logger)
      cb->logger(cb->componentEnvironment, name ? name : "?", fmi2Error, "logStatusError",
                 "fmuGUID %s does not match this binary (%s)", guid ? guid : "(null)", FC_GUID);
    return NULL;
  }
  c = (fc_inst*)calloc(1, sizeof(fc_inst));
  if (!c) return NULL;
  c->cb = cb; c->type = type; c->logging = logging ? 1 : 0;
  snprintf(c->name, sizeof(c->name), "%s", name ? name : "arm");
  fc_defaults(c);
  return c;
}

void fmi2FreeInstance(fmi2Component comp) { free(comp); }

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDefined, fmi2Real tstop) {
  fc_inst* c = (fc_inst*)comp;
  (void)stopDefined; (void)tstop;
  if (tolDefined) {
    if (!(tol > 0.0) || !isfinite(tol)) return fc_fail(c, "logStatusError", "tolerance must be a finite number > 0");
    c->d.rtol = tol; c->d.atol = 1e-2 * tol;
  }
  c->d.time = t0; c->d.t_last_ok = t0;
  return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
  ((fc_inst*)comp)->d.phase = FC_INIT;
  return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
  fc_inst* c = (fc_inst*)comp;
  int st;
  if (c->d.integrator != 1 && c->d.integrator != 2)
    return fc_fail(c, "logStatusError", "integrator must be 1 (DOP853) or 2 (RK4)");
  if (c->d.substeps < 1) return fc_fail(c, "logStatusError", "rk4_substeps must be >= 1");
  if (!(c->d.rtol > 0.0) || !(c->d.atol > 0.0) || !(c->d.max_defl > 0.0))
    return fc_fail(c, "logStatusError", "rtol, atol and max_deflection must be > 0");
  if ((st = fc_state_status(c, c->d.x))) return fc_breakdown(c, st, c->d.x, c->d.time);
  c->d.phase = FC_RUN;
  return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
  ((fc_inst*)comp)->d.phase = FC_TERMINATED;
  return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
  fc_defaults((fc_inst*)comp);
  return fmi2OK;
}

/* ---- values ---- */
fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
  fc_inst* c = (fc_inst*)comp;
  double y[FC_NY], dx[FC_NX];
  int have_y = 0, have_dx = 0;
  size_t k;
  for (k = 0; k < n; ++k) {
    fmi2ValueReference r = vr[k];
    if (r < FC_VR_DER) v[k] = c->d.x[r];
    else if (r < FC_VR_U) {
      if (!have_dx) { if (fc_ode_fn(c->d.x, c->d.u, 0, dx)) return fc_breakdown(c, FC_MODEL_ERROR, c->d.x, c->d.time); have_dx = 1; }
      v[k] = dx[r - FC_VR_DER];
    } else if (r < FC_VR_Y) v[k] = c->d.u[r - FC_VR_U];
    else if (r < FC_VR_P) {
      if (!have_y) { fc_out_fn(c->d.x, y); have_y = 1; }
      v[k] = y[r - FC_VR_Y];
    } else if (r == FC_VR_P) v[k] = c->d.rtol;
    else if (r == FC_VR_P + 1) v[k] = c->d.atol;
    else if (r == FC_VR_P + 2) v[k] = c->d.max_defl;
    else { fc_log(c, fmi2Error, "logStatusError", "no Real variable with value reference %u", r); return fmi2Error; }
  }
  return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
  fc_inst* c = (fc_inst*)comp;
  size_t k;
  for (k = 0; k < n; ++k) {
    fmi2ValueReference r = vr[k];
    int before = c->d.phase == FC_INSTANTIATED || c->d.phase == FC_INIT;
    if (r < FC_VR_DER && before) c->d.x[r] = v[k];
    else if (r >= FC_VR_U && r < FC_VR_Y) c->d.u[r - FC_VR_U] = v[k];
    else if (r == FC_VR_P && before) c->d.rtol = v[k];
    else if (r == FC_VR_P + 1 && before) c->d.atol = v[k];
    else if (r == FC_VR_P + 2 && before) c->d.max_defl = v[k];
    else { fc_log(c, fmi2Error, "logStatusError", "Real variable %u cannot be set now", r); return fmi2Error; }
  }
  return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
  fc_inst* c = (fc_inst*)comp;
  size_t k;
  for (k = 0; k < n; ++k) {
    if (vr[k] == 0) v[k] = c->d.integrator;
    else if (vr[k] == 1) v[k] = c->d.substeps;
    else { fc_log(c, fmi2Error, "logStatusError", "no Integer variable %u", vr[k]); return fmi2Error; }
  }
  return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
  fc_inst* c = (fc_inst*)comp;
  size_t k;
  if (c->d.phase != FC_INSTANTIATED && c->d.phase != FC_INIT) return fc_fail(c, "logStatusError", "parameters are fixed after initialisation");
  for (k = 0; k < n; ++k) {
    if (vr[k] == 0) c->d.integrator = v[k];
    else if (vr[k] == 1) c->d.substeps = v[k];
    else { fc_log(c, fmi2Error, "logStatusError", "no Integer variable %u", vr[k]); return fmi2Error; }
  }
  return fmi2OK;
}

static fmi2Status fc_none(fc_inst* c, size_t n, const char* what) {
  if (n == 0) return fmi2OK;
  fc_log(c, fmi2Error, "logStatusError", "the model has no %s variables", what);
  return fmi2Error;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { (void)vr; (void)v; return fc_none((fc_inst*)c, n, "Boolean"); }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { (void)vr; (void)v; return fc_none((fc_inst*)c, n, "Boolean"); }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { (void)vr; (void)v; return fc_none((fc_inst*)c, n, "String"); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { (void)vr; (void)v; return fc_none((fc_inst*)c, n, "String"); }

/* ---- FMU state: a copy of the numeric data ---- */
fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate* s) {
  if (!*s) *s = malloc(sizeof(fc_data));
  if (!*s) return fmi2Error;
  memcpy(*s, &((fc_inst*)comp)->d, sizeof(fc_data));
  return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate s) {
  if (!s) return fmi2Error;
  memcpy(&((fc_inst*)comp)->d, s, sizeof(fc_data));
  return fmi2OK;
}
fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate* s) { (void)comp; free(*s); *s = NULL; return fmi2OK; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate s, size_t* size) { (void)comp; (void)s; *size = sizeof(fc_data); return fmi2OK; }
fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate s, fmi2Byte b[], size_t size) {
  if (size < sizeof(fc_data)) return fc_fail((fc_inst*)comp, "logStatusError", "serialisation buffer too small");
  memcpy(b, s, sizeof(fc_data));
  return fmi2OK;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte b[], size_t size, fmi2FMUstate* s) {
  if (size != sizeof(fc_data)) return fc_fail((fc_inst*)comp, "logStatusError", "serialised state has the wrong size");
  return fmi2GetFMUstate(comp, s) == fmi2OK ? (memcpy(*s, b, size), fmi2OK) : fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[]) {
  (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz;
  fc_log((fc_inst*)comp, fmi2Error, "logStatusError", "directional derivatives are not provided");
  return fmi2Error;
}

/* ---- model exchange ---- */
fmi2Status fmi2EnterEventMode(fmi2Component comp) { (void)comp; return fmi2OK; }

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo* e) {
  (void)comp;
  e->newDiscreteStatesNeeded = fmi2False; e->terminateSimulation = fmi2False;
  e->nominalsOfContinuousStatesChanged = fmi2False; e->valuesOfContinuousStatesChanged = fmi2False;
  e->nextEventTimeDefined = fmi2False; e->nextEventTime = 0.0;
  return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) { (void)comp; return fmi2OK; }

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean* enterEventMode, fmi2Boolean* terminateSimulation) {
  fc_inst* c = (fc_inst*)comp;
  int st;
  (void)noSetFMUStatePriorToCurrentPoint;
  *enterEventMode = fmi2False; *terminateSimulation = fmi2False;
  if ((st = fc_state_status(c, c->d.x))) { *terminateSimulation = fmi2True; return fc_breakdown(c, st, c->d.x, c->d.time); }
  return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real t) { ((fc_inst*)comp)->d.time = t; return fmi2OK; }

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
  fc_inst* c = (fc_inst*)comp;
  if (nx != FC_NX) return fc_fail(c, "logStatusError", "wrong number of continuous states");
  memcpy(c->d.x, x, sizeof(c->d.x));
  return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real dx[], size_t nx) {
  fc_inst* c = (fc_inst*)comp;
  size_t i;
  if (nx != FC_NX) return fc_fail(c, "logStatusError", "wrong number of state derivatives");
  if (fc_ode_fn(c->d.x, c->d.u, 0, dx)) return fc_breakdown(c, FC_MODEL_ERROR, c->d.x, c->d.time);
  for (i = 0; i < nx; ++i)
    if (!isfinite(dx[i])) {
      int st = fc_state_status(c, c->d.x);
      return fc_breakdown(c, st ? st : FC_NONFINITE, c->d.x, c->d.time);
    }
  return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real z[], size_t ni) { (void)z; return fc_none((fc_inst*)comp, ni, "event indicator"); }

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
  fc_inst* c = (fc_inst*)comp;
  if (nx != FC_NX) return fc_fail(c, "logStatusError", "wrong number of continuous states");
  memcpy(x, c->d.x, sizeof(c->d.x));
  return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
  size_t i;
  (void)comp;
  for (i = 0; i < nx; ++i) x[i] = 1.0;
  return fmi2OK;
}

/* ---- co-simulation: the simulator's integrators, torque held over the step ---- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) {
  (void)vr; (void)order; (void)v;
  return fc_none((fc_inst*)comp, n, "interpolated input");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[]) {
  (void)vr; (void)order; (void)v;
  return fc_none((fc_inst*)comp, n, "output derivative");
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real H, fmi2Boolean noSetPrior) {
  fc_inst* c = (fc_inst*)comp;
  fc_opts o;
  fc_run r;
  double tg[2], X[2 * FC_NX], U[2];
  int st;
  (void)noSetPrior;
  if (c->d.phase != FC_RUN) return fc_fail(c, "logStatusError", "fmi2DoStep called outside step mode");
  if (!(H > 0.0)) return fc_fail(c, "logStatusError", "communicationStepSize must be > 0");
  fc_set_opts(c, &o);
  memset(&r, 0, sizeof(r));
  tg[0] = t; tg[1] = t + H;
  memcpy(X, c->d.x, sizeof(c->d.x));
  U[0] = c->d.u[0]; U[1] = c->d.u[1];
  r.o = &o; r.n_out = 2; r.tgrid = tg; r.X = X; r.U = U;
  /* first step size as the simulator's: min(1 ms, the output interval); then carried across steps */
  r.h = c->d.h_set ? c->d.h : (H < o.h0 ? H : o.h0);
  st = fc_interval(&r, 0);
  c->d.h = r.h; c->d.h_set = 1;
  if (st) {
    if (r.partial) { memcpy(c->d.x, X + FC_NX, sizeof(c->d.x)); c->d.time = r.t_last; c->d.t_last_ok = r.t_last; }
    c->d.terminated = 1;
    return fc_breakdown(c, st, r.xfail, r.t_last);
  }
  memcpy(c->d.x, X + FC_NX, sizeof(c->d.x));
  c->d.time = t + H; c->d.t_last_ok = c->d.time;
  return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
  fc_log((fc_inst*)comp, fmi2Error, "logStatusError", "fmi2CancelStep: steps are not asynchronous");
  return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status* v) {
  (void)comp;
  if (s != fmi2DoStepStatus) return fmi2Discard;
  *v = fmi2OK;
  return fmi2OK;
}
fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real* v) {
  if (s != fmi2LastSuccessfulTime) return fmi2Discard;
  *v = ((fc_inst*)comp)->d.t_last_ok;
  return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer* v) { (void)comp; (void)s; (void)v; return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean* v) {
  if (s != fmi2Terminated) return fmi2Discard;
  *v = ((fc_inst*)comp)->d.terminated ? fmi2True : fmi2False;
  return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String* v) { (void)comp; (void)s; (void)v; return fmi2Discard; }
