/* Contact between the links, in C: the twin of swimmer.model.geometry's clearance and contact angle, and of
 * the surrogate's contact-free box (swimmer.fluid.surrogate.contact_free_half_width), for the FMUs that carry
 * no Python.
 *
 * Two congruent ellipses overlap exactly when the boundary of one enters the other, so the signed clearance
 * of links i and j is the minimum over t of f_j(x_i(t)), f_j = (x'/a)^2 + (y'/b)^2 - 1 in link j's frame: a
 * trigonometric polynomial of degree 2 in t, minimised by sampling and Newton's method as geometry._trig_min
 * does. Positive when apart, zero at contact. Nondimensional (a = 1).
 */
#include <math.h>
#include <stddef.h>

#include "fluid.h"

#define TRIG_SAMPLES 48   /* geometry._SAMPLES */

/* geometry._trig_min: the minimum over t of c0 + c1 cos t + s1 sin t + c2 cos 2t + s2 sin 2t */
static double trig_min(const double *c)
{
    double best = INFINITY, t0 = 0.0;
    for (int k = 0; k < TRIG_SAMPLES; k++) {
        double t = 2.0 * SWF_PI * k / TRIG_SAMPLES;
        double f = c[0] + c[1] * cos(t) + c[2] * sin(t) + c[3] * cos(2 * t) + c[4] * sin(2 * t);
        if (f < best) {
            best = f;
            t0 = t;
        }
    }
    for (int i = 0; i < 30; i++) {
        double d1 = -c[1] * sin(t0) + c[2] * cos(t0) - 2 * c[3] * sin(2 * t0) + 2 * c[4] * cos(2 * t0);
        double d2 = -c[1] * cos(t0) - c[2] * sin(t0) - 4 * c[3] * cos(2 * t0) - 4 * c[4] * sin(2 * t0);
        if (d2 <= 0.0)
            break;
        double step = d1 / d2;
        t0 -= step;
        if (fabs(step) < 1e-14)
            break;
    }
    double f = c[0] + c[1] * cos(t0) + c[2] * sin(t0) + c[3] * cos(2 * t0) + c[4] * sin(2 * t0);
    return f < best ? f : best;
}

/* geometry.pair_clearance of link i (centre ci, axis angle ai) against link j (cj, aj) */
static double pair_clearance(double b, const double *ci, double ai, const double *cj, double aj)
{
    double dx = ci[0] - cj[0], dy = ci[1] - cj[1], cj_ = cos(-aj), sj_ = sin(-aj);
    double p[2] = {cj_ * dx - sj_ * dy, sj_ * dx + cj_ * dy};  /* i's centre in j's frame */
    double angle = ai - aj, c = cos(angle), s = sin(angle);
    double u[2] = {c * SWF_A, s * SWF_A}, w[2] = {-s * b, c * b}, scale[2] = {1.0 / (SWF_A * SWF_A), 1.0 / (b * b)};
    double coef[5] = {0.0, 0.0, 0.0, 0.0, 0.0};
    for (int k = 0; k < 2; k++) {
        coef[0] += scale[k] * (p[k] * p[k] + 0.5 * u[k] * u[k] + 0.5 * w[k] * w[k]);
        coef[1] += scale[k] * 2.0 * p[k] * u[k];
        coef[2] += scale[k] * 2.0 * p[k] * w[k];
        coef[3] += scale[k] * 0.5 * (u[k] * u[k] - w[k] * w[k]);
        coef[4] += scale[k] * u[k] * w[k];
    }
    coef[0] -= 1.0;
    return trig_min(coef);
}

/* geometry.link_angles and centres: the axis angle phi_j of every link (phi_0 = 0, phi_j = phi_{j-1} + theta_j)
 * and its centre r_j in link 0's frame (r_0 = 0, r_j = r_{j-1} + l e(phi_{j-1}) + l e(phi_j), summed left to right:
 * numpy's cumsum of l (e(phi_{j-1}) + e(phi_j)) can differ in the last bit) */
void swf_chain(int n_links, const double *theta, double l, double *phi, double (*centres)[2])
{
    phi[0] = centres[0][0] = centres[0][1] = 0.0;
    for (int j = 1; j < n_links; j++) {
        phi[j] = phi[j - 1] + theta[j - 1];
        centres[j][0] = centres[j - 1][0] + l * cos(phi[j - 1]) + l * cos(phi[j]);
        centres[j][1] = centres[j - 1][1] + l * sin(phi[j - 1]) + l * sin(phi[j]);
    }
}

/* geometry.min_clearance: the smallest pair_clearance of the chain (n_links links, shape theta); +inf for one
 * link. *pair_i, *pair_j (when not NULL) name the pair. */
double swf_min_clearance(double b, double l, int n_links, const double *theta, int *pair_i, int *pair_j)
{
    double phi[SWF_MAX_LINKS], r[SWF_MAX_LINKS][2], best = INFINITY;
    int bi = 0, bj = 0;
    swf_chain(n_links, theta, l, phi, r);
    for (int i = 0; i < n_links; i++)
        for (int j = i + 1; j < n_links; j++) {
            double value = pair_clearance(b, r[i], phi[i], r[j], phi[j]);
            if (value < best) {
                best = value;
                bi = i;
                bj = j;
            }
        }
    if (pair_i)
        *pair_i = bi;
    if (pair_j)
        *pair_j = bj;
    return best;
}

/* Whether no shape on the boundary of [-s, s]^n_hinges (9 points per edge, numpy.linspace(-1, 1, 9), the
 * corners among them) has touching links */
static int box_is_free(double b, double l, int n_hinges, double s)
{
    long points = 1;
    for (int i = 0; i < n_hinges; i++)
        points *= 9;
    for (long index = 0; index < points; index++) {
        double theta[SWF_MAX_LINKS];
        int edge = 0;
        long rest = index;
        for (int i = n_hinges - 1; i >= 0; i--) {
            int k = (int)(rest % 9);
            rest /= 9;
            theta[i] = s * (-1.0 + 0.25 * k);
            edge |= k == 0 || k == 8;
        }
        if (edge && !(swf_min_clearance(b, l, n_hinges + 1, theta, NULL, NULL) > 0.0))
            return 0;
    }
    return 1;
}

/* surrogate.contact_free_half_width: the largest s (rad) such that box_is_free; pi when even pi is; by
 * bisection to xtol */
double swf_contact_free_half_width(double b, double l, int n_hinges, double xtol)
{
    if (n_hinges == 0 || box_is_free(b, l, n_hinges, SWF_PI))
        return SWF_PI;
    double lo = 0.0, hi = SWF_PI;
    while (hi - lo > xtol) {
        double mid = 0.5 * (lo + hi);
        if (box_is_free(b, l, n_hinges, mid))
            lo = mid;
        else
            hi = mid;
    }
    return lo;
}

/* geometry.contact_angle: the hinge angle (rad, in (0, pi]) at which two neighbouring links first touch, by
 * bisection on their clearance to xtol; pi when they never touch */
double swf_contact_angle(double b, double l, double xtol)
{
    double angle = SWF_PI;
    if (swf_min_clearance(b, l, 2, &angle, NULL, NULL) > 0.0)
        return SWF_PI;
    double lo = 0.0, hi = SWF_PI;
    while (hi - lo > xtol) {
        double mid = 0.5 * (lo + hi);
        if (swf_min_clearance(b, l, 2, &mid, NULL, NULL) > 0.0)
            lo = mid;
        else
            hi = mid;
    }
    return lo;
}
