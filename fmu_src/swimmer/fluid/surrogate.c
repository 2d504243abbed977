/* The Chebyshev surrogate of M(Theta)'s body and fluid parts, built in C.
 *
 * The twin of swimmer.fluid.surrogate.ChebyshevInertia's construction, for the FMUs that carry no Python:
 * the nodes per link chosen at the corners of the box |theta_i| <= half_width, the parts sampled on the
 * tensor grid of second-kind Chebyshev points (the mirror symmetry Theta -> -Theta, M -> S M S halving the
 * solves), coefficients by a type-I DCT along each axis, and the degree grown (8, 16, then predicted from
 * the observed geometric rate) until the largest scaled error at 24 validation shapes per hinge angle,
 * max |dM_ij| / sqrt(M_ii M_jj), is at most tol. One difference: the validation shapes are a Kronecker
 * sequence (arcsine-distributed per angle, as the Python ones), not numpy's random numbers, so the two can
 * settle on different degrees where an error lands close to tol; both are then within tol of the solves.
 *
 * swf_kernel_series then makes of the coefficients what the motion kernel steps with (swk_model_set_series):
 * the derivative series and the packed triangles, as ChebyshevInertia._prepare and kernel._packed_series do.
 *
 * Nondimensional as bie.c. The caller checks that the box is contact-free (swf_contact_free_half_width).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fluid.h"

#define FIRST_DEGREES_0 8     /* surrogate.FIRST_DEGREES */
#define FIRST_DEGREES_1 16
#define MAX_DEGREE 160        /* surrogate.MAX_DEGREE */
#define MAX_SOLVES 20000      /* surrogate.MAX_SOLVES */
#define CHECKS_PER_HINGE 24   /* surrogate.CHECKS_PER_HINGE */

enum {
    SWF_SURROGATE_OK = 0,
    SWF_SURROGATE_UNRESOLVED = 1,   /* the added mass is not resolved at a corner of the box */
    SWF_SURROGATE_TOO_MANY = 2,     /* the next degree would need more than MAX_SOLVES solves */
    SWF_SURROGATE_DEGREE = 3,       /* MAX_DEGREE reached without tol */
    SWF_SURROGATE_MEMORY = 4,
    SWF_SURROGATE_ARGUMENTS = 5
};

typedef struct {
    double b, l, half_width;
    int n_links, n, dim, nodes, solves;
    double *work;      /* the fluid solver's workspace */
    double *added;     /* one added mass, 3N x 3N */
} builder;

static long power(long base, int exponent)
{
    long out = 1;
    for (int i = 0; i < exponent; i++)
        out *= base;
    return out;
}

/* (body, fluid) at the scaled shape x = theta / half_width, into out (2 dim^2) */
static int parts(builder *s, const double *x, double *out)
{
    double theta[SWF_MAX_LINKS];
    for (int i = 0; i < s->n; i++)
        theta[i] = s->half_width * x[i];
    int status = swf_added_mass(s->b, s->l, s->n_links, theta, s->nodes, s->work, s->added);
    if (status)
        return SWF_SURROGATE_UNRESOLVED;
    swf_generalised_parts(s->b, s->l, s->n_links, theta, s->added, out, out + s->dim * s->dim);
    s->solves++;
    return 0;
}

/* The parts on the tensor grid of `degree + 1` points cos(pi k / degree) per axis (C order, entry innermost);
 * grid point k mirrors to degree - k, which is the linear index total - 1 - index */
static int grid_values(builder *s, int degree, double *values)
{
    long total = power(degree + 1, s->n), entry = 2L * s->dim * s->dim;
    double x[SWF_MAX_LINKS];
    for (long index = 0; index < total; index++) {
        long image = total - 1 - index;
        double *out = values + index * entry;
        if (image < index) {
            const double *mirror = values + image * entry;
            for (int part = 0; part < 2; part++)
                for (int i = 0; i < s->dim; i++)
                    for (int j = 0; j < s->dim; j++) {
                        long at = (long)part * s->dim * s->dim + i * s->dim + j;
                        out[at] = ((i == 0) == (j == 0) ? 1.0 : -1.0) * mirror[at];
                    }
            continue;
        }
        long rest = index;
        for (int axis = s->n - 1; axis >= 0; axis--) {
            x[axis] = cos(SWF_PI * (double)(rest % (degree + 1)) / degree);
            rest /= degree + 1;
        }
        int status = parts(s, x, out);
        if (status)
            return status;
    }
    return 0;
}

/* chebyshev.coefficients in place: along each axis, c_k = (2 - [k = 0 or degree]) / (2 degree) ... as
 * scipy's DCT-I divided by degree with the two ends halved */
static int coefficients(int n, int degree, long entry, double *values)
{
    int length = degree + 1;
    double *line = malloc(sizeof(double) * length), *cosines = malloc(sizeof(double) * length * length);
    if (!line || !cosines) {
        free(line);
        free(cosines);
        return SWF_SURROGATE_MEMORY;
    }
    for (int k = 0; k < length; k++)
        for (int m = 0; m < length; m++)
            cosines[k * length + m] = cos(SWF_PI * (double)((long)k * m % (2L * degree)) / degree);
    long total = power(length, n);
    for (int axis = 0; axis < n; axis++) {
        long stride = power(length, n - 1 - axis) * entry;  /* between neighbours along this axis */
        for (long start = 0; start < total * entry; start++) {
            if ((start / stride) % length)
                continue;  /* not the first element of a line along this axis */
            for (int m = 0; m < length; m++)
                line[m] = values[start + m * stride];
            for (int k = 0; k < length; k++) {
                /* DCT-I: x_0 + (-1)^k x_D + 2 sum_{0<m<D} x_m cos(pi k m / D) */
                double sum = line[0] + ((k % 2) ? -line[degree] : line[degree]);
                for (int m = 1; m < degree; m++)
                    sum += 2.0 * line[m] * cosines[k * length + m];
                sum /= degree;
                if (k == 0 || k == degree)
                    sum *= 0.5;
                values[start + k * stride] = sum;
            }
        }
    }
    free(line);
    free(cosines);
    return 0;
}

/* The series (coefficients as `coefficients` leaves them) at the scaled shape x, into out (entry values) */
static void evaluate(int n, int degree, long entry, const double *coef, const double *x, double *out)
{
    int length = degree + 1;
    double basis[SWF_MAX_LINKS][MAX_DEGREE + 1];
    for (int axis = 0; axis < n; axis++) {
        double angle = acos(fmax(-1.0, fmin(1.0, x[axis])));
        for (int k = 0; k < length; k++)
            basis[axis][k] = cos(angle * k);
    }
    memset(out, 0, sizeof(double) * entry);
    long total = power(length, n);
    for (long index = 0; index < total; index++) {
        double weight = 1.0;
        long rest = index;
        for (int axis = n - 1; axis >= 0; axis--) {
            weight *= basis[axis][rest % length];
            rest /= length;
        }
        const double *c = coef + index * entry;
        for (long e = 0; e < entry; e++)
            out[e] += weight * c[e];
    }
}

/* surrogate._scaled_error: max |predicted - exact| / sqrt(d_i d_j), d = diag(body + fluid) of exact */
static double scaled_error(int dim, const double *predicted, const double *exact)
{
    double d[SWF_MAX_LINKS + 2], worst = 0.0;
    for (int i = 0; i < dim; i++)
        d[i] = exact[i * dim + i] + exact[dim * dim + i * dim + i];
    for (int part = 0; part < 2; part++)
        for (int i = 0; i < dim; i++)
            for (int j = 0; j < dim; j++) {
                long at = (long)part * dim * dim + i * dim + j;
                double e = fabs(predicted[at] - exact[at]) / sqrt(d[i] * d[j]);
                if (e > worst || e != e)
                    worst = e;
            }
    return worst;
}

/* surrogate.ChebyshevInertia._next_degree */
static int next_degree(int tried, const int *degrees, const double *errors, double tol, int *out)
{
    int degree = degrees[tried - 1];
    if (tried < 2) {
        *out = FIRST_DEGREES_1;
        return 0;
    }
    double d1 = degrees[tried - 2], e1 = errors[tried - 2], d2 = degree, e2 = errors[tried - 1];
    double rate = (e1 > 0.0 && e2 > 0.0) ? log(e2 / e1) / (d2 - d1) : 0.0;
    double guess = rate < 0.0 ? d2 + log(tol / e2) / rate : 2.0 * d2;
    int next = (int)ceil(1.15 * guess / 2.0) * 2;
    if (next < degree + 4)
        next = degree + 4;
    if (next > 2 * degree)
        next = 2 * degree;
    if (degree >= MAX_DEGREE)
        return SWF_SURROGATE_DEGREE;
    *out = next < MAX_DEGREE ? next : MAX_DEGREE;
    return 0;
}

/* The surrogate of n_links (2..12) links on |theta_i| <= half_width to the scaled accuracy tol. On success
 * (0) *coef is a malloc'ed array of (degree + 1)^n x 2 x dim x dim doubles (C order: the degrees, then body
 * and fluid, dim = n_links + 2), the caller's to free; *degree, *nodes, *error (the largest scaled error at
 * the validation shapes) and *solves describe it. Otherwise an SWF_SURROGATE_* code, *error and *degree the
 * last ones tried. */
int swf_surrogate(double b, double l, int n_links, double half_width, double tol, double **coef, int *degree,
                  int *nodes, double *error, int *solves)
{
    *coef = NULL;
    *degree = 0;
    *error = INFINITY;
    *solves = 0;
    if (n_links < 2 || n_links > SWF_MAX_LINKS || !(b > 0.0) || !(l > 1.0) || !(half_width > 0.0) || !(tol > 0.0))
        return SWF_SURROGATE_ARGUMENTS;
    builder s = {b, l, half_width, n_links, n_links - 1, n_links + 2, 0, 0, NULL, NULL};
    long entry = 2L * s.dim * s.dim, n_checks = (long)CHECKS_PER_HINGE * s.n;
    s.work = malloc(sizeof(double) * swf_added_mass_workspace(n_links));
    s.added = malloc(sizeof(double) * 9 * n_links * n_links);
    double *checks = malloc(sizeof(double) * n_checks * s.n), *exact = malloc(sizeof(double) * n_checks * entry);
    double *predicted = malloc(sizeof(double) * entry), *values = NULL;
    int status = SWF_SURROGATE_MEMORY, tried = 0, degrees[64];
    double errors[64];
    if (!s.work || !s.added || !checks || !exact || !predicted)
        goto done;

    /* the nodes per link: the most that a corner of the box needs */
    for (long corner = 0; corner < (1L << s.n); corner++) {
        double theta[SWF_MAX_LINKS], estimate;
        int count;
        for (int i = 0; i < s.n; i++)
            theta[i] = (corner >> i) & 1 ? half_width : -half_width;
        status = swf_choose_nodes(b, l, n_links, theta, tol, s.work, &count, &estimate);
        if (status) {
            status = SWF_SURROGATE_UNRESOLVED;
            goto done;
        }
        if (count > s.nodes)
            s.nodes = count;
    }
    /* the validation shapes: x = cos(pi u), u a Kronecker sequence with the generalised golden ratio's powers */
    double phi = 2.0;
    for (int i = 0; i < 30; i++)
        phi = pow(1.0 + phi, 1.0 / (s.n + 1));
    for (long k = 0; k < n_checks; k++)
        for (int i = 0; i < s.n; i++) {
            double u = 0.5 + (k + 1) * pow(1.0 / phi, i + 1);
            checks[k * s.n + i] = cos(SWF_PI * (u - floor(u)));
        }
    for (long k = 0; k < n_checks; k++)
        if ((status = parts(&s, checks + k * s.n, exact + k * entry)))
            goto done;

    int current = FIRST_DEGREES_0;
    for (;;) {
        long total = power(current + 1, s.n);
        if (s.solves + total / 2 > MAX_SOLVES) {
            status = SWF_SURROGATE_TOO_MANY;
            goto done;
        }
        free(values);
        values = malloc(sizeof(double) * total * entry);
        if (!values) {
            status = SWF_SURROGATE_MEMORY;
            goto done;
        }
        if ((status = grid_values(&s, current, values)) || (status = coefficients(s.n, current, entry, values)))
            goto done;
        double worst = 0.0;
        for (long k = 0; k < n_checks; k++) {
            evaluate(s.n, current, entry, values, checks + k * s.n, predicted);
            double e = scaled_error(s.dim, predicted, exact + k * entry);
            if (e > worst || e != e)
                worst = e;
        }
        degrees[tried] = current;
        errors[tried++] = worst;
        *degree = current;
        *error = worst;
        if (worst <= tol)
            break;
        if (tried == 64 || (status = next_degree(tried, degrees, errors, tol, &current))) {
            status = status ? status : SWF_SURROGATE_DEGREE;
            goto done;
        }
    }
    *coef = values;
    values = NULL;
    status = SWF_SURROGATE_OK;
done:
    *nodes = s.nodes;
    *solves = s.solves;
    free(values);
    free(s.work);
    free(s.added);
    free(checks);
    free(exact);
    free(predicted);
    return status;
}

/* The number of doubles of swf_kernel_series's two outputs, for n_links links at `degree` */
void swf_kernel_series_sizes(int n_links, int degree, long *rhs_length, long *parts_length)
{
    int n = n_links - 1, dim = n_links + 2, packed = dim * (dim + 1) / 2;
    long blocks = power(degree + 1, n);
    *rhs_length = blocks * (1 + n) * packed;
    *parts_length = blocks * 2L * packed;
}

/* What swk_model_set_series takes, from swf_surrogate's coefficients (ChebyshevInertia._prepare with
 * kernel._packed_series): per grid block, the upper triangles (row by row) of M = body + fluid and of
 * dM/dtheta_1..n (the derivative series of M along each axis, numpy's chebder, divided by half_width and
 * padded with a zero to the full degree) into rhs, and of body and fluid into parts. 0, or
 * SWF_SURROGATE_MEMORY. */
int swf_kernel_series(int n_links, int degree, double half_width, const double *coef, double *rhs, double *parts)
{
    int n = n_links - 1, dim = n_links + 2, length = degree + 1, packed = dim * (dim + 1) / 2;
    long blocks = power(length, n), square = (long)dim * dim;
    double *total = malloc(sizeof(double) * blocks * square), *line = malloc(sizeof(double) * length);
    double *derivative = malloc(sizeof(double) * blocks * square);
    if (!total || !line || !derivative) {
        free(total);
        free(line);
        free(derivative);
        return SWF_SURROGATE_MEMORY;
    }
    for (long k = 0; k < blocks; k++) {
        const double *c = coef + k * 2 * square;
        int at = 0;
        for (long e = 0; e < square; e++)
            total[k * square + e] = c[e] + c[square + e];
        for (int i = 0; i < dim; i++)
            for (int j = i; j < dim; j++, at++) {
                rhs[k * (1 + n) * packed + at] = total[k * square + i * dim + j];
                parts[k * 2 * packed + at] = c[i * dim + j];
                parts[k * 2 * packed + packed + at] = c[square + i * dim + j];
            }
    }
    for (int axis = 0; axis < n; axis++) {
        long stride = power(length, n - 1 - axis);  /* blocks between neighbours along this axis */
        for (long start = 0; start < blocks; start++) {
            if ((start / stride) % length)
                continue;
            for (long e = 0; e < square; e++) {
                for (int m = 0; m < length; m++)
                    line[m] = total[(start + m * stride) * square + e];
                /* numpy.polynomial.chebyshev.chebder, in its order of operations */
                double out[MAX_DEGREE + 1];
                for (int j = degree; j > 2; j--) {
                    out[j - 1] = (2 * j) * line[j];
                    line[j - 2] += (j * line[j]) / (j - 2);
                }
                if (degree > 1)
                    out[1] = 4 * line[2];
                if (degree > 0)
                    out[0] = line[1];
                out[degree] = 0.0;
                for (int m = 0; m < length; m++)
                    derivative[(start + m * stride) * square + e] = out[m] / half_width;
            }
        }
        for (long k = 0; k < blocks; k++) {
            int at = 0;
            for (int i = 0; i < dim; i++)
                for (int j = i; j < dim; j++, at++)
                    rhs[k * (1 + n) * packed + (1 + axis) * packed + at] = derivative[k * square + i * dim + j];
        }
    }
    free(total);
    free(line);
    free(derivative);
    return 0;
}
