/* The swimmer's motion, compiled: the one runtime definition of its equations and their integration.
 *
 * What it holds (docs/model.md sections 6 to 8; nondimensional: lengths in a, times in a/U, masses
 * in rho pi a^2):
 * - the Chebyshev surrogate of M(Theta) and of its shape derivatives (coefficients fitted in Python,
 *   swimmer.fluid.surrogate), evaluated by the three-term recurrence; outside the surrogate's box of
 *   shapes, or without one, M comes from a callback (the Python model's direct solves, or the C fluid's,
 *   ../fluid/mass_matrix.c);
 * - the right-hand side of y = (u, v, Omega, theta_1..n, dtheta_1..n, x, y, beta [, W]) with hinge
 *   torques: none, constant, the HingeFeedback law (swimmer.model.control), or a callback;
 * - DOP853 as scipy.integrate.DOP853 defines it (its error estimate, step-size control and initial
 *   step), its tables generated from scipy's own at build time (kernel_tables.h, kernel_build.py);
 *   the interpolant of a step is computed only when a time inside the step is asked for;
 * - the conserved quantities E, T_body, T_fluid, V, px, py, h;
 * - the solver's state, serialised with a format number and a CRC-32.
 *
 * The pose is integrated relative to the pose at the start (or restart) and mapped back on output,
 * so a translated or rotated start gives the same shape history bit for bit (the model's symmetry).
 *
 * Errors are codes (SWK_*); the values that explain one (the time, the shape, the torques) are kept in
 * the model for the caller to word the message. Nothing here allocates after swk_model_new and
 * swk_model_set_series; a model and its solvers are used from one thread at a time.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "kernel_tables.h"

/* glibc 2.29 gave pow a new symbol version; bind the old one (the same function for finite arguments), so that
 * the library loads on glibc 2.17 and newer as the FMU's other binaries do (swimmer_fmu/native/glibc_compat.h). */
#if defined(__gnu_linux__) && defined(__x86_64__)
__asm__(".symver pow,pow@GLIBC_2.2.5");
#endif

#define MAX_HINGES 11                   /* MAX_LINKS - 1 (swimmer.model.defaults) */
#define MAX_SIZE (2 * MAX_HINGES + 7)   /* the longest state: 2n + 6, and W */
#define MAX_DIM (MAX_HINGES + 3)        /* order of M */
#define MAX_DEGREE 160                  /* swimmer.fluid.surrogate.MAX_DEGREE */
#define STAGES_EXTENDED 16              /* DOP853: 12 stages, the new f, 3 for the interpolant */

enum {
    SWK_OK = 0,
    SWK_MORE = 1,         /* the step budget of this call is spent: call again */
    SWK_CHECK = 2,        /* a step ended outside the contact-free box: the caller checks for contact */
    SWK_CALLBACK = 3,     /* a callback failed (its error is the caller's) */
    SWK_NOT_SPD = 4,      /* M is not positive definite at error_values[0..n) */
    SWK_TORQUE = 5,       /* the torques error_values[0..n) at error_time are not finite */
    SWK_TOO_SMALL = 6,    /* the step size fell below the spacing of the numbers at t */
    SWK_OUTSIDE = 7,      /* a shape outside the surrogate's box and no callback */
    SWK_BAD_STATE = 8,    /* a serialised state that does not fit (error_values[0] says how) */
    SWK_BAD_TIME = 9      /* a time outside what the solver can give without stepping backwards */
};

enum { TORQUE_NONE = 0, TORQUE_CONSTANT = 1, TORQUE_FEEDBACK = 2, TORQUE_CALLBACK = 3 };

/* M's body and fluid parts and dM/dtheta (all dim x dim, row-major; d_matrix n of them) at theta; `context` is
 * what swk_model_set_mass_callback was given with it (the C fluid's model; the Python callback ignores it) */
typedef int (*swk_mass_fn)(void *context, const double *theta, double *body, double *fluid, double *d_matrix);
/* tau (n values) at time t and the absolute state y */
typedef int (*swk_torque_fn)(double t, const double *y, double *tau);

typedef struct {
    int n, dim, size, work;
    double k[MAX_HINGES];
    int degree;              /* -1: no surrogate */
    double half_width;       /* the surrogate's box |theta_i| <= half_width */
    double free_half_width;  /* no contact while every |theta_i| <= this (< 0: check every step) */
    double *rhs_series;      /* (degree+1)^n blocks of (1 + n) packed matrices: M, dM/dtheta_1.. */
    double *parts_series;    /* (degree+1)^n blocks of 2 packed matrices: body, fluid */
    double *work_a, *work_b; /* contraction buffers */
    swk_mass_fn mass;
    void *mass_context;
    int torque_mode;
    double tau[MAX_HINGES];
    double gains[5];         /* Kp, Kd, Kbeta, KOmega, beta_ref */
    double theta_ref[MAX_HINGES];
    swk_torque_fn torque;
    double error_time;
    double error_values[MAX_DIM];
} swk_model;

typedef struct {
    int size;
    double rtol, atol;
    double t, t_old, h_abs, h_previous;
    double y[MAX_SIZE], y_old[MAX_SIZE], f[MAX_SIZE];
    double K[STAGES_EXTENDED][MAX_SIZE];
    double origin[3];        /* the pose the relative pose is measured from */
    int stepped;             /* a step was taken since the (re)start: [t_old, t] has an interpolant */
    int dense;               /* the interpolant's extra stages K[13..15] are computed */
    int64_t nfev, steps, rejected;
} swk_solver;

static int packed(int dim) { return dim * (dim + 1) / 2; }

static int blocks(const swk_model *mo)
{
    int count = 1;
    for (int i = 0; i < mo->n; i++) count *= mo->degree + 1;
    return count;
}

/* -- the model ------------------------------------------------------------------------------------ */

swk_model *swk_model_new(int n, const double *k, int work)
{
    if (n < 0 || n > MAX_HINGES) return NULL;
    swk_model *mo = calloc(1, sizeof *mo);
    if (!mo) return NULL;
    mo->n = n;
    mo->dim = n + 3;
    mo->size = 2 * n + 6 + (work != 0);
    mo->work = work != 0;
    for (int i = 0; i < n; i++) mo->k[i] = k[i];
    mo->degree = -1;
    mo->free_half_width = -1.0;
    return mo;
}

void swk_model_free(swk_model *mo)
{
    if (!mo) return;
    free(mo->rhs_series);
    free(mo->parts_series);
    free(mo->work_a);
    free(mo->work_b);
    free(mo);
}

/* Copy the surrogate's series (see swk_model); n = 0 takes degree 0 and the constant matrices.
 * Returns 0, or -1 when out of memory or the degree is out of range. */
int swk_model_set_series(swk_model *mo, int degree, double half_width, double free_half_width,
                         const double *rhs_series, const double *parts_series)
{
    if (degree < 0 || degree > MAX_DEGREE || (mo->n == 0 && degree != 0)) return -1;
    mo->degree = degree;
    int count = blocks(mo), p = packed(mo->dim);
    size_t rhs_len = (size_t)count * (1 + mo->n) * p, parts_len = (size_t)count * 2 * p;
    size_t buffer_len = rhs_len / (degree + 1) + 1;
    free(mo->rhs_series);
    free(mo->parts_series);
    free(mo->work_a);
    free(mo->work_b);
    mo->rhs_series = malloc(rhs_len * sizeof(double));
    mo->parts_series = malloc(parts_len * sizeof(double));
    mo->work_a = malloc(buffer_len * sizeof(double));
    mo->work_b = malloc(buffer_len * sizeof(double));
    if (!mo->rhs_series || !mo->parts_series || !mo->work_a || !mo->work_b) {
        mo->degree = -1;
        return -1;
    }
    memcpy(mo->rhs_series, rhs_series, rhs_len * sizeof(double));
    memcpy(mo->parts_series, parts_series, parts_len * sizeof(double));
    mo->half_width = half_width;
    mo->free_half_width = free_half_width;
    return 0;
}

void swk_model_set_mass_callback(swk_model *mo, swk_mass_fn mass, void *context)
{
    mo->mass = mass;
    mo->mass_context = context;
}

void swk_model_set_torque_none(swk_model *mo) { mo->torque_mode = TORQUE_NONE; }

void swk_model_set_torque_constant(swk_model *mo, const double *tau)
{
    mo->torque_mode = TORQUE_CONSTANT;
    for (int i = 0; i < mo->n; i++) mo->tau[i] = tau[i];
}

/* gains: Kp, Kd, Kbeta, KOmega, beta_ref; theta_ref: n values */
void swk_model_set_torque_feedback(swk_model *mo, const double *gains, const double *theta_ref)
{
    mo->torque_mode = TORQUE_FEEDBACK;
    for (int i = 0; i < 5; i++) mo->gains[i] = gains[i];
    for (int i = 0; i < mo->n; i++) mo->theta_ref[i] = theta_ref[i];
}

void swk_model_set_torque_callback(swk_model *mo, swk_torque_fn torque)
{
    mo->torque_mode = TORQUE_CALLBACK;
    mo->torque = torque;
}

double swk_model_error_time(const swk_model *mo) { return mo->error_time; }

const double *swk_model_error_values(const swk_model *mo) { return mo->error_values; }

/* -- M(Theta) ------------------------------------------------------------------------------------- */

/* The tensor Chebyshev series `series` ((degree+1)^n blocks of `width` values) at the scaled shape x:
 * contracted one axis at a time, the first axis first, with T_j(x_i) from the recurrence. */
static void series_value(swk_model *mo, const double *series, int width, const double *x, double *out)
{
    int d1 = mo->degree + 1, n = mo->n;
    if (n == 0) {
        memcpy(out, series, (size_t)width * sizeof(double));
        return;
    }
    double basis[MAX_DEGREE + 1];
    size_t rest = (size_t)width;
    for (int i = 1; i < n; i++) rest *= d1;
    const double *source = series;
    for (int axis = 0; axis < n; axis++) {
        double *target = axis == n - 1 ? out : (axis % 2 ? mo->work_b : mo->work_a);
        basis[0] = 1.0;
        if (d1 > 1) basis[1] = x[axis];
        for (int j = 2; j < d1; j++) basis[j] = 2.0 * x[axis] * basis[j - 1] - basis[j - 2];
        for (size_t i = 0; i < rest; i++) target[i] = basis[0] * source[i];
        for (int j = 1; j < d1; j++) {
            const double *row = source + (size_t)j * rest, c = basis[j];
            for (size_t i = 0; i < rest; i++) target[i] += c * row[i];
        }
        source = target;
        if (axis < n - 1) rest /= d1;
    }
}

static void unpack(int dim, const double *p, double *full)
{
    for (int i = 0, q = 0; i < dim; i++)
        for (int j = i; j < dim; j++, q++) full[i * dim + j] = full[j * dim + i] = p[q];
}

static int inside(const swk_model *mo, const double *theta)
{
    if (mo->degree < 0) return 0;
    for (int i = 0; i < mo->n; i++)
        if (!(fabs(theta[i]) <= mo->half_width)) return 0;  /* (false for NaN) */
    return 1;
}

/* M and dM/dtheta at theta (dim x dim and n x dim x dim) */
static int mass_and_derivatives(swk_model *mo, const double *theta, double *M, double *dM)
{
    int n = mo->n, dim = mo->dim, p = packed(dim), dd = dim * dim;
    if (inside(mo, theta)) {
        double x[MAX_HINGES], values[(MAX_HINGES + 1) * MAX_DIM * (MAX_DIM + 1) / 2];
        for (int i = 0; i < n; i++) x[i] = theta[i] / mo->half_width;
        series_value(mo, mo->rhs_series, (1 + n) * p, x, values);
        unpack(dim, values, M);
        for (int m = 0; m < n; m++) unpack(dim, values + (1 + m) * p, dM + m * dd);
        return SWK_OK;
    }
    if (!mo->mass) return SWK_OUTSIDE;
    double body[MAX_DIM * MAX_DIM], fluid[MAX_DIM * MAX_DIM];
    if (mo->mass(mo->mass_context, theta, body, fluid, dM)) return SWK_CALLBACK;
    for (int i = 0; i < dd; i++) M[i] = body[i] + fluid[i];
    return SWK_OK;
}

static int mass_parts(swk_model *mo, const double *theta, double *body, double *fluid)
{
    int n = mo->n, dim = mo->dim, p = packed(dim);
    if (inside(mo, theta)) {
        double x[MAX_HINGES], values[2 * MAX_DIM * (MAX_DIM + 1) / 2];
        for (int i = 0; i < n; i++) x[i] = theta[i] / mo->half_width;
        series_value(mo, mo->parts_series, 2 * p, x, values);
        unpack(dim, values, body);
        unpack(dim, values + p, fluid);
        return SWK_OK;
    }
    if (!mo->mass) return SWK_OUTSIDE;
    double dM[MAX_HINGES * MAX_DIM * MAX_DIM];
    return mo->mass(mo->mass_context, theta, body, fluid, dM) ? SWK_CALLBACK : SWK_OK;
}

/* -- the right-hand side -------------------------------------------------------------------------- */

/* Solve A x = b in place (A: dim x dim symmetric, overwritten by its Cholesky factor; b becomes x).
 * Returns 0, or -1 if A is not positive definite. */
static int solve_spd(int dim, double *A, double *b)
{
    for (int j = 0; j < dim; j++) {
        double d = A[j * dim + j];
        for (int k = 0; k < j; k++) d -= A[j * dim + k] * A[j * dim + k];
        if (!(d > 0.0)) return -1;
        d = sqrt(d);
        A[j * dim + j] = d;
        for (int i = j + 1; i < dim; i++) {
            double s = A[i * dim + j];
            for (int k = 0; k < j; k++) s -= A[i * dim + k] * A[j * dim + k];
            A[i * dim + j] = s / d;
        }
    }
    for (int i = 0; i < dim; i++) {
        double s = b[i];
        for (int k = 0; k < i; k++) s -= A[i * dim + k] * b[k];
        b[i] = s / A[i * dim + i];
    }
    for (int i = dim - 1; i >= 0; i--) {
        double s = b[i];
        for (int k = i + 1; k < dim; k++) s -= A[k * dim + i] * b[k];
        b[i] = s / A[i * dim + i];
    }
    return 0;
}

/* The state y (relative pose) mapped to the inertial frame of `origin` */
static void absolute(int n, const double *origin, const double *y, double *out, int size)
{
    int ix = 3 + 2 * n;
    double c = cos(origin[2]), s = sin(origin[2]);
    memcpy(out, y, (size_t)size * sizeof(double));
    out[ix] = origin[0] + c * y[ix] - s * y[ix + 1];
    out[ix + 1] = origin[1] + s * y[ix] + c * y[ix + 1];
    out[ix + 2] = origin[2] + y[ix + 2];
}

static int torques(swk_model *mo, double t, const double *y, const double *origin, double *tau)
{
    int n = mo->n;
    if (mo->torque_mode == TORQUE_CONSTANT) {
        for (int i = 0; i < n; i++) tau[i] = mo->tau[i];
        return SWK_OK;
    }
    if (mo->torque_mode == TORQUE_FEEDBACK) {
        const double *g = mo->gains;
        double beta = origin[2] + y[3 + 2 * n + 2];
        double heading = g[2] * (beta - g[4]) + g[3] * y[2];
        for (int i = 0; i < n; i++) tau[i] = -g[0] * (y[3 + i] - mo->theta_ref[i]) - g[1] * y[3 + n + i] - heading;
    } else {
        double full[MAX_SIZE];
        absolute(n, origin, y, full, mo->size);
        if (mo->torque(t, full, tau)) return SWK_CALLBACK;
    }
    for (int i = 0; i < n; i++) {
        if (!isfinite(tau[i])) {
            mo->error_time = t;
            for (int j = 0; j < n; j++) mo->error_values[j] = tau[j];
            return SWK_TORQUE;
        }
    }
    return SWK_OK;
}

/* dy/dt at (t, y), the pose of y relative to `origin` (which only the torques see) */
static int rhs(swk_model *mo, double t, const double *y, const double *origin, double *out)
{
    int n = mo->n, dim = mo->dim, dd = dim * dim;
    double M[MAX_DIM * MAX_DIM], dM[MAX_HINGES * MAX_DIM * MAX_DIM];
    double zeta[MAX_DIM], g[MAX_DIM], force[MAX_DIM], dMz[MAX_HINGES * MAX_DIM], tau[MAX_HINGES];
    const double *theta = y + 3;
    int code = mass_and_derivatives(mo, theta, M, dM);
    if (code) return code;
    for (int i = 0; i < 3; i++) zeta[i] = y[i];
    for (int i = 0; i < n; i++) zeta[3 + i] = y[3 + n + i];
    for (int i = 0; i < dim; i++) {
        double s = 0.0;
        for (int j = 0; j < dim; j++) s += M[i * dim + j] * zeta[j];
        g[i] = s;
    }
    for (int m = 0; m < n; m++)
        for (int i = 0; i < dim; i++) {
            double s = 0.0;
            for (int j = 0; j < dim; j++) s += dM[m * dd + i * dim + j] * zeta[j];
            dMz[m * dim + i] = s;  /* (dM_m zeta)_i */
        }
    for (int i = 0; i < dim; i++) {
        double s = 0.0;
        for (int m = 0; m < n; m++) s += zeta[3 + m] * dMz[m * dim + i];
        force[i] = -s;
    }
    double u = zeta[0], v = zeta[1], omega = zeta[2];
    force[0] += omega * g[1];
    force[1] -= omega * g[0];
    force[2] += v * g[0] - u * g[1];
    for (int m = 0; m < n; m++) {
        double s = 0.0;
        for (int j = 0; j < dim; j++) s += dMz[m * dim + j] * zeta[j];
        force[3 + m] += 0.5 * s - mo->k[m] * theta[m];
    }
    int driven = mo->torque_mode != TORQUE_NONE && n > 0;
    if (driven) {
        code = torques(mo, t, y, origin, tau);
        if (code) return code;
        for (int m = 0; m < n; m++) force[3 + m] += tau[m];
    }
    if (solve_spd(dim, M, force)) {
        for (int i = 0; i < n; i++) mo->error_values[i] = theta[i];
        return SWK_NOT_SPD;
    }
    double c = cos(y[3 + 2 * n + 2]), s = sin(y[3 + 2 * n + 2]);
    for (int i = 0; i < 3; i++) out[i] = force[i];
    for (int i = 0; i < n; i++) {
        out[3 + i] = zeta[3 + i];
        out[3 + n + i] = force[3 + i];
    }
    out[3 + 2 * n] = u * c - v * s;
    out[3 + 2 * n + 1] = u * s + v * c;
    out[3 + 2 * n + 2] = omega;
    if (mo->work) {
        double w = 0.0;
        for (int m = 0; m < n; m++) w += (driven ? tau[m] : 0.0) * zeta[3 + m];
        out[2 * n + 6] = w;
    }
    return SWK_OK;
}

/* dy/dt of a state y (its pose in the inertial frame), for the tests' comparison with numpy's */
int swk_rhs(swk_model *mo, double t, const double *y, double *out)
{
    const double origin[3] = {0.0, 0.0, 0.0};
    return rhs(mo, t, y, origin, out);
}

/* E, T_body, T_fluid, V, px, py, h of each of `count` states (rows of `size`), 7 values per row */
int swk_conserved(swk_model *mo, int count, const double *states, double *out)
{
    int n = mo->n, dim = mo->dim;
    for (int r = 0; r < count; r++) {
        const double *y = states + (size_t)r * mo->size;
        double body[MAX_DIM * MAX_DIM], fluid[MAX_DIM * MAX_DIM], zeta[MAX_DIM];
        int code = mass_parts(mo, y + 3, body, fluid);
        if (code) return code;
        for (int i = 0; i < 3; i++) zeta[i] = y[i];
        for (int i = 0; i < n; i++) zeta[3 + i] = y[3 + n + i];
        double t_body = 0.0, t_fluid = 0.0, pot = 0.0, g[3];
        for (int i = 0; i < dim; i++) {
            double sb = 0.0, sf = 0.0;
            for (int j = 0; j < dim; j++) {
                sb += body[i * dim + j] * zeta[j];
                sf += fluid[i * dim + j] * zeta[j];
            }
            t_body += zeta[i] * sb;
            t_fluid += zeta[i] * sf;
            if (i < 3) g[i] = sb + sf;  /* momenta in link 0's frame */
        }
        for (int i = 0; i < n; i++) pot += y[3 + i] * y[3 + i] * mo->k[i];
        t_body *= 0.5;
        t_fluid *= 0.5;
        pot *= 0.5;
        double x0 = y[3 + 2 * n], y0 = y[4 + 2 * n], beta = y[5 + 2 * n];
        double c = cos(beta), s = sin(beta);
        double px = c * g[0] - s * g[1], py = s * g[0] + c * g[1];
        double *o = out + (size_t)r * 7;
        o[0] = t_body + t_fluid + pot;
        o[1] = t_body;
        o[2] = t_fluid;
        o[3] = pot;
        o[4] = px;
        o[5] = py;
        o[6] = g[2] + x0 * py - y0 * px;
    }
    return SWK_OK;
}

/* -- DOP853 ---------------------------------------------------------------------------------------- */

static double rms(int size, const double *x, const double *scale)
{
    double s = 0.0;
    for (int i = 0; i < size; i++) s += (x[i] / scale[i]) * (x[i] / scale[i]);
    return sqrt(s) / sqrt((double)size);
}

/* scipy.integrate._ivp.common.select_initial_step with an unbounded interval and no maximum step */
static int initial_step(swk_solver *s, swk_model *mo, double *h_abs)
{
    int size = s->size;
    double scale[MAX_SIZE], y1[MAX_SIZE], f1[MAX_SIZE], diff[MAX_SIZE];
    for (int i = 0; i < size; i++) scale[i] = s->atol + fabs(s->y[i]) * s->rtol;
    double d0 = rms(size, s->y, scale), d1 = rms(size, s->f, scale);
    double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    for (int i = 0; i < size; i++) y1[i] = s->y[i] + h0 * s->f[i];
    int code = rhs(mo, s->t + h0, y1, s->origin, f1);
    s->nfev++;
    if (code) return code;
    for (int i = 0; i < size; i++) diff[i] = f1[i] - s->f[i];
    double d2 = rms(size, diff, scale) / h0;
    double h1 = (d1 <= 1e-15 && d2 <= 1e-15) ? fmax(1e-6, h0 * 1e-3)
                                             : pow(0.01 / fmax(d1, d2), 1.0 / (SWK_ERROR_ORDER + 1));
    *h_abs = fmin(100.0 * h0, h1);
    return SWK_OK;
}

/* Start (or restart) at time t from the absolute state y: the pose there becomes the origin.
 * first_step <= 0: scipy's estimate (one more right-hand side). Counters are kept on a restart. */
int swk_solver_start(swk_solver *s, swk_model *mo, double rtol, double atol, double t, const double *y,
                     double first_step)
{
    int n = mo->n, ix = 3 + 2 * n;
    s->size = mo->size;
    s->rtol = rtol;
    s->atol = atol;
    s->t = s->t_old = t;
    s->h_previous = 0.0;
    memcpy(s->y, y, (size_t)s->size * sizeof(double));
    for (int i = 0; i < 3; i++) {
        s->origin[i] = y[ix + i];
        s->y[ix + i] = 0.0;
    }
    memcpy(s->y_old, s->y, sizeof s->y);
    memset(s->K, 0, sizeof s->K);
    s->stepped = s->dense = 0;
    int code = rhs(mo, t, s->y, s->origin, s->f);
    s->nfev++;
    if (code) return code;
    if (first_step > 0.0) {
        s->h_abs = first_step;
        return SWK_OK;
    }
    return initial_step(s, mo, &s->h_abs);
}

/* One accepted step (after any rejected ones), ending at t_bound at the latest; on failure the
 * solver is as it was. scipy's RungeKutta._step_impl with DOP853's error norm. */
static int step(swk_solver *s, swk_model *mo, double t_bound)
{
    int size = s->size;
    double t = s->t, h_abs = s->h_abs;
    double min_step = 10.0 * fabs(nextafter(t, INFINITY) - t);
    double y_new[MAX_SIZE], f_new[MAX_SIZE], stage[MAX_SIZE], scale[MAX_SIZE];
    double (*K)[MAX_SIZE] = s->K;
    int rejected = 0;
    if (h_abs < min_step) h_abs = min_step;
    for (;;) {
        if (h_abs < min_step) return SWK_TOO_SMALL;
        double t_new = t + h_abs;
        if (t_new - t_bound > 0) t_new = t_bound;
        double h = t_new - t;
        h_abs = fabs(h);
        memcpy(K[0], s->f, (size_t)size * sizeof(double));
        for (int st = 1; st < SWK_STAGES; st++) {
            for (int i = 0; i < size; i++) {
                double dy = 0.0;
                for (int j = 0; j < st; j++) dy += K[j][i] * SWK_A[st][j];
                stage[i] = s->y[i] + dy * h;
            }
            int code = rhs(mo, t + SWK_C[st] * h, stage, s->origin, K[st]);
            s->nfev++;
            if (code) return code;
        }
        for (int i = 0; i < size; i++) {
            double sum = 0.0;
            for (int j = 0; j < SWK_STAGES; j++) sum += K[j][i] * SWK_B[j];
            y_new[i] = s->y[i] + h * sum;
        }
        int code = rhs(mo, t + h, y_new, s->origin, f_new);
        s->nfev++;
        if (code) return code;
        memcpy(K[SWK_STAGES], f_new, (size_t)size * sizeof(double));
        double err5 = 0.0, err3 = 0.0;
        for (int i = 0; i < size; i++) {
            scale[i] = s->atol + fmax(fabs(s->y[i]), fabs(y_new[i])) * s->rtol;
            double e5 = 0.0, e3 = 0.0;
            for (int j = 0; j <= SWK_STAGES; j++) {
                e5 += K[j][i] * SWK_E5[j];
                e3 += K[j][i] * SWK_E3[j];
            }
            e5 /= scale[i];
            e3 /= scale[i];
            err5 += e5 * e5;
            err3 += e3 * e3;
        }
        double error_norm = 0.0;
        if (err5 != 0.0 || err3 != 0.0) error_norm = h_abs * err5 / sqrt((err5 + 0.01 * err3) * size);
        if (error_norm < 1.0) {
            double factor = error_norm == 0.0 ? SWK_MAX_FACTOR
                                              : fmin(SWK_MAX_FACTOR, SWK_SAFETY * pow(error_norm, SWK_ERROR_EXPONENT));
            if (rejected) factor = fmin(1.0, factor);
            h_abs *= factor;
            s->h_previous = h;
            memcpy(s->y_old, s->y, sizeof s->y);
            s->t_old = t;
            s->t = t_new;
            memcpy(s->y, y_new, (size_t)size * sizeof(double));
            memcpy(s->f, f_new, (size_t)size * sizeof(double));
            s->h_abs = h_abs;
            s->stepped = 1;
            s->dense = 0;
            s->steps++;
            return SWK_OK;
        }
        h_abs *= fmax(SWK_MIN_FACTOR, SWK_SAFETY * pow(error_norm, SWK_ERROR_EXPONENT));
        rejected = 1;
        s->rejected++;
    }
}

/* The interpolant's extra stages of the last step (scipy's DOP853._dense_output_impl) */
static int dense_stages(swk_solver *s, swk_model *mo)
{
    int size = s->size;
    double h = s->h_previous, stage[MAX_SIZE];
    for (int st = SWK_STAGES + 1; st < STAGES_EXTENDED; st++) {
        for (int i = 0; i < size; i++) {
            double dy = 0.0;
            for (int j = 0; j < st; j++) dy += s->K[j][i] * SWK_A[st][j];
            stage[i] = s->y_old[i] + dy * h;
        }
        int code = rhs(mo, s->t_old + SWK_C[st] * h, stage, s->origin, s->K[st]);
        s->nfev++;
        if (code) return code;
    }
    s->dense = 1;
    return SWK_OK;
}

/* The absolute state at time t: the solver's own at its time, else the last step's interpolant */
static int state_at(swk_solver *s, swk_model *mo, double t, double *out)
{
    int size = s->size;
    if (t == s->t) {
        absolute(mo->n, s->origin, s->y, out, size);
        return SWK_OK;
    }
    if (!s->stepped || t < s->t_old || t > s->t) return SWK_BAD_TIME;
    if (!s->dense) {
        int code = dense_stages(s, mo);
        if (code) return code;
    }
    double h = s->h_previous, x = (t - s->t_old) / h, rel[MAX_SIZE];
    for (int i = 0; i < size; i++) {
        double F[SWK_POWER], dy = s->y[i] - s->y_old[i];
        F[0] = dy;
        F[1] = h * s->K[0][i] - dy;
        F[2] = 2.0 * dy - h * (s->f[i] + s->K[0][i]);
        for (int r = 0; r < SWK_POWER - 3; r++) {
            double sum = 0.0;
            for (int j = 0; j < STAGES_EXTENDED; j++) sum += SWK_D[r][j] * s->K[j][i];
            F[3 + r] = h * sum;
        }
        double value = 0.0;
        for (int q = 0; q < SWK_POWER; q++) {
            value += F[SWK_POWER - 1 - q];
            value *= q % 2 == 0 ? x : 1.0 - x;
        }
        rel[i] = value + s->y_old[i];
    }
    absolute(mo->n, s->origin, rel, out, size);
    return SWK_OK;
}

/* Whether the shape at the solver's time may touch: outside the contact-free box (or without one) */
static int needs_check(const swk_solver *s, const swk_model *mo)
{
    if (mo->free_half_width < 0.0) return 1;
    for (int i = 0; i < mo->n; i++)
        if (!(fabs(s->y[3 + i]) <= mo->free_half_width)) return 1;
    return 0;
}

/* Fill out[i] (rows of size) with the states at times[*filled..count) (non-decreasing, from the
 * solver's time on), stepping as needed, no step ending beyond t_bound, and at most max_steps steps.
 * Returns SWK_OK when all are filled; SWK_MORE when the steps are spent; SWK_CHECK after a step whose
 * end needs a contact check (call again to go on); an error code otherwise. */
int swk_sample(swk_solver *s, swk_model *mo, int count, const double *times, double *out, double t_bound,
               int max_steps, int *filled)
{
    int steps = 0;
    while (*filled < count) {
        double t = times[*filled];
        if (t <= s->t) {
            int code = state_at(s, mo, t, out + (size_t)*filled * s->size);
            if (code) return code;
            ++*filled;
            continue;
        }
        if (steps == max_steps) return SWK_MORE;
        int code = step(s, mo, t_bound);
        if (code) return code;
        steps++;
        if (needs_check(s, mo)) return SWK_CHECK;
    }
    return SWK_OK;
}

/* The absolute state at the solver's time (out: size values) and that time */
double swk_solver_state(const swk_solver *s, const swk_model *mo, double *out)
{
    absolute(mo->n, s->origin, s->y, out, s->size);
    return s->t;
}

double swk_solver_time(const swk_solver *s) { return s->t; }
double swk_solver_step_start(const swk_solver *s) { return s->stepped ? s->t_old : s->t; }
double swk_solver_next_step(const swk_solver *s) { return s->h_abs; }
int64_t swk_solver_nfev(const swk_solver *s) { return s->nfev; }
int64_t swk_solver_steps(const swk_solver *s) { return s->steps; }
int swk_solver_bytes(void) { return (int)sizeof(swk_solver); }

/* -- the state's serialisation --------------------------------------------------------------------- */

#define STATE_MAGIC 0x4b575753u  /* "SWWK" */
#define STATE_FORMAT 1u

static uint32_t crc32(const unsigned char *data, size_t len)
{
    uint32_t crc = 0xffffffffu;
    for (size_t i = 0; i < len; i++) {
        crc ^= data[i];
        for (int b = 0; b < 8; b++) crc = (crc >> 1) ^ (0xedb88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}

static void put_u64(unsigned char **p, uint64_t v)
{
    for (int i = 0; i < 8; i++) *(*p)++ = (unsigned char)(v >> (8 * i));
}

static uint64_t get_u64(const unsigned char **p)
{
    uint64_t v = 0;
    for (int i = 0; i < 8; i++) v |= (uint64_t)*(*p)++ << (8 * i);
    return v;
}

static void put_f64(unsigned char **p, double x)
{
    uint64_t v;
    memcpy(&v, &x, 8);
    put_u64(p, v);
}

static double get_f64(const unsigned char **p)
{
    uint64_t v = get_u64(p);
    double x;
    memcpy(&x, &v, 8);
    return x;
}

/* doubles in a serialised state: 7 scalars, y, y_old, f, K, origin */
static size_t state_doubles(int size) { return 7 + (size_t)size * (3 + STAGES_EXTENDED) + 3; }

/* Length in bytes of a serialised state of a solver with `size` entries */
int swk_state_length(int size) { return (int)(4 * 8 + 8 * state_doubles(size) + 3 * 8 + 8); }

/* Serialise the solver into buf (swk_state_length(size) bytes): magic, format, size, flags; rtol,
 * atol, t, t_old, h_abs, h_previous, then the arrays, the counters, and a CRC-32 of all before it.
 * Every number little-endian, doubles as their IEEE bits: exact, and the same on every platform. */
int swk_state_save(const swk_solver *s, unsigned char *buf)
{
    unsigned char *p = buf;
    int size = s->size;
    put_u64(&p, STATE_MAGIC);
    put_u64(&p, STATE_FORMAT);
    put_u64(&p, (uint64_t)size);
    put_u64(&p, (uint64_t)(s->stepped | (s->dense << 1)));
    const double scalars[7] = {s->rtol, s->atol, s->t, s->t_old, s->h_abs, s->h_previous, 0.0};
    for (int i = 0; i < 7; i++) put_f64(&p, scalars[i]);
    for (int i = 0; i < size; i++) put_f64(&p, s->y[i]);
    for (int i = 0; i < size; i++) put_f64(&p, s->y_old[i]);
    for (int i = 0; i < size; i++) put_f64(&p, s->f[i]);
    for (int st = 0; st < STAGES_EXTENDED; st++)
        for (int i = 0; i < size; i++) put_f64(&p, s->K[st][i]);
    for (int i = 0; i < 3; i++) put_f64(&p, s->origin[i]);
    put_u64(&p, (uint64_t)s->nfev);
    put_u64(&p, (uint64_t)s->steps);
    put_u64(&p, (uint64_t)s->rejected);
    put_u64(&p, crc32(buf, (size_t)(p - buf)));
    return (int)(p - buf);
}

/* Restore a state saved by swk_state_save into s (a solver of `size` entries and tolerance rtol).
 * Returns 0, or a reason (s unchanged): 1 not a kernel state (length, magic), 2 another format,
 * 3 damaged (checksum), 4 another state length, 5 another tolerance. */
int swk_state_load(swk_solver *s, const unsigned char *buf, int len, int size, double rtol)
{
    if (len < 4 * 8 || len != swk_state_length(size)) return 1;
    const unsigned char *p = buf;
    if (get_u64(&p) != STATE_MAGIC) return 1;
    if (get_u64(&p) != STATE_FORMAT) return 2;
    const unsigned char *end = buf + len - 8;
    const unsigned char *q = end;
    if (get_u64(&q) != crc32(buf, (size_t)(end - buf))) return 3;
    if (get_u64(&p) != (uint64_t)size) return 4;
    uint64_t flags = get_u64(&p);
    double scalars[7];
    for (int i = 0; i < 7; i++) scalars[i] = get_f64(&p);
    if (scalars[0] != rtol) return 5;
    swk_solver r;
    memset(&r, 0, sizeof r);
    r.size = size;
    r.stepped = (int)(flags & 1u);
    r.dense = (int)((flags >> 1) & 1u);
    r.rtol = scalars[0];
    r.atol = scalars[1];
    r.t = scalars[2];
    r.t_old = scalars[3];
    r.h_abs = scalars[4];
    r.h_previous = scalars[5];
    for (int i = 0; i < size; i++) r.y[i] = get_f64(&p);
    for (int i = 0; i < size; i++) r.y_old[i] = get_f64(&p);
    for (int i = 0; i < size; i++) r.f[i] = get_f64(&p);
    for (int st = 0; st < STAGES_EXTENDED; st++)
        for (int i = 0; i < size; i++) r.K[st][i] = get_f64(&p);
    for (int i = 0; i < 3; i++) r.origin[i] = get_f64(&p);
    r.nfev = (int64_t)get_u64(&p);
    r.steps = (int64_t)get_u64(&p);
    r.rejected = (int64_t)get_u64(&p);
    *s = r;
    return 0;
}
