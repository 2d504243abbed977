/* The added mass at an automatically chosen resolution, the generalised mass matrix's parts, and the direct
 * model of M(Theta), in C.
 *
 * The twins of swimmer/fluid/added_mass.py (choose_nodes, the symmetrised matrix at Q nodes), of
 * swimmer/fluid/mass_matrix.py (generalised_parts: R^T M_body R and R^T M_added R; dR) and of
 * swimmer.fluid.surrogate.DirectInertia (solves with fourth-order differences: the model outside the
 * surrogate's box), for the FMUs that carry no Python; tests/test_fluid_c.py holds them to the Python ones.
 * Nondimensional as there: lengths in a, masses in rho pi a^2; matrices row-major. Nothing here allocates but
 * swf_direct_model_new (the direct model as the motion kernel's mass callback: its context, with a workspace).
 */
#include <math.h>
#include <stddef.h>
#include <stdlib.h>

#include "fluid.h"

#define SWF_UPSAMPLE 4                    /* bie.added_mass_bie's default */

/* added_mass.NODE_LADDER: the node counts tried, coarse to fine */
static const int LADDER[] = {24, 32, 48, 64, 96, 128, 192, 256, 384, 512};
#define LADDER_SIZE ((int)(sizeof LADDER / sizeof LADDER[0]))

/* doubles of workspace that swf_added_mass and swf_choose_nodes need for n_links links (the finest rung) */
long swf_added_mass_workspace(int n_links)
{
    return swf_bie_workspace(n_links, LADDER[LADDER_SIZE - 1], SWF_UPSAMPLE);
}

/* defaults.link_inertia: m = b, J = b (1 + b^2) / 4 */
static void link_inertia(double b, double *m, double *J)
{
    *m = b;
    *J = b * (1.0 + b * b) / 4.0;
}

/* The symmetrised added mass (M + M^T) / 2 (3N x 3N) with `nodes` nodes per link (added_mass.added_mass with
 * the method "bie:nodes"): swf_bie's status */
int swf_added_mass(double b, double l, int n_links, const double *theta, int nodes, double *work, double *out)
{
    int status = swf_bie(b, l, n_links, theta, nodes, SWF_UPSAMPLE, work, out), modes = 3 * n_links;
    if (status)
        return status;
    for (int i = 0; i < modes; i++)
        for (int j = i + 1; j < modes; j++) {
            double mean = 0.5 * (out[i * modes + j] + out[j * modes + i]);
            out[i * modes + j] = out[j * modes + i] = mean;
        }
    return 0;
}

/* added_mass.scaled_difference: max |first - second| / sqrt(s_i s_j), s = |diag(M_body + second)| */
static double scaled_difference(double b, int modes, const double *first, const double *second)
{
    double m, J, s[SWF_MAX_MODES], worst = 0.0;
    link_inertia(b, &m, &J);
    for (int i = 0; i < modes; i++)
        s[i] = fabs((i % 3 == 2 ? J : m) + second[i * modes + i]);
    for (int i = 0; i < modes; i++)
        for (int j = 0; j < modes; j++) {
            double d = fabs(first[i * modes + j] - second[i * modes + j]) / sqrt(s[i] * s[j]);
            if (d > worst || d != d)
                worst = d;
        }
    return worst;
}

/* added_mass.choose_nodes: walk up the ladder of node counts until one changes the raw matrix by at most tol
 * (scaled) from the one before; *nodes is that count, *estimate the change. 0; 1 when even the finest count
 * does not reach tol (*estimate is then its change); 2 for bad arguments. */
int swf_choose_nodes(double b, double l, int n_links, const double *theta, double tol, double *work, int *nodes,
                     double *estimate)
{
    double previous[SWF_MAX_MODES * SWF_MAX_MODES], current[SWF_MAX_MODES * SWF_MAX_MODES];
    int modes = 3 * n_links;
    if (n_links < 1 || n_links > SWF_MAX_LINKS || !(tol > 0.0))
        return 2;
    *estimate = 0.0;
    *nodes = LADDER[0];
    if (n_links == 1)  /* one ellipse: the self-operators are exact */
        return 0;
    int status = swf_bie(b, l, n_links, theta, LADDER[0], SWF_UPSAMPLE, work, previous);
    if (status)
        return status == 1 ? 1 : 2;
    for (int r = 1; r < LADDER_SIZE; r++) {
        status = swf_bie(b, l, n_links, theta, LADDER[r], SWF_UPSAMPLE, work, current);
        if (status)
            return status == 1 ? 1 : 2;
        *estimate = scaled_difference(b, modes, previous, current);
        *nodes = LADDER[r];
        if (*estimate <= tol)
            return 0;
        for (int i = 0; i < modes * modes; i++)
            previous[i] = current[i];
    }
    return 1;
}

/* geometry.centre_jacobian: d r_j / d theta_m = sum_{i=m..j} w_i e'(phi_i), w_j = l, else 2 l (m <= j) */
static void centre_derivative(const double *phi, double l, int j, int m, double *dx, double *dy)
{
    *dx = *dy = 0.0;
    for (int i = m; i <= j; i++) {
        double weight = i == j ? l : 2.0 * l;
        *dx += weight * -sin(phi[i]);
        *dy += weight * cos(phi[i]);
    }
}

/* mass_matrix.velocity_map: R(Theta) (3N x (n+3)), xi = R zeta, from geometry.centres and centre_jacobian */
static void velocity_map(int n_links, const double *theta, double l, double *R)
{
    int n = n_links - 1, cols = n + 3;
    double phi[SWF_MAX_LINKS], r[SWF_MAX_LINKS][2];
    swf_chain(n_links, theta, l, phi, r);
    for (int i = 0; i < 3 * n_links * cols; i++)
        R[i] = 0.0;
    for (int j = 0; j < n_links; j++) {
        double *u = R + (3 * j) * cols, *v = u + cols, *w = v + cols;
        u[0] = 1.0;
        v[1] = 1.0;
        u[2] = -r[j][1];
        v[2] = r[j][0];
        w[2] = 1.0;
        for (int k = 1; k <= j; k++) {
            centre_derivative(phi, l, j, k, u + 2 + k, v + 2 + k);
            w[2 + k] = 1.0;
        }
    }
}

/* mass_matrix.generalised_parts: body = R^T M_body R and fluid = R^T added R, each (n+3) x (n+3), from the
 * added mass `added` (3N x 3N) at the shape theta */
void swf_generalised_parts(double b, double l, int n_links, const double *theta, const double *added, double *body,
                           double *fluid)
{
    double R[SWF_MAX_MODES * (SWF_MAX_LINKS + 2)], AR[SWF_MAX_MODES * (SWF_MAX_LINKS + 2)], m, J;
    int modes = 3 * n_links, cols = n_links + 2;
    link_inertia(b, &m, &J);
    velocity_map(n_links, theta, l, R);
    for (int a = 0; a < modes; a++)
        for (int j = 0; j < cols; j++) {
            double sum = 0.0;
            for (int c = 0; c < modes; c++)
                sum += added[a * modes + c] * R[c * cols + j];
            AR[a * cols + j] = sum;
        }
    for (int i = 0; i < cols; i++)
        for (int j = 0; j < cols; j++) {
            double sb = 0.0, sf = 0.0;
            for (int a = 0; a < modes; a++) {
                sb += R[a * cols + i] * (a % 3 == 2 ? J : m) * R[a * cols + j];
                sf += R[a * cols + i] * AR[a * cols + j];
            }
            body[i * cols + j] = sb;
            fluid[i * cols + j] = sf;
        }
}

/* mass_matrix.velocity_map_derivatives: dR/dtheta_m (n of them, each 3N x (n+3)), from geometry.centre_jacobian
 * and centre_hessian */
static void velocity_map_derivatives(int n_links, const double *theta, double l, double *dR)
{
    int n = n_links - 1, cols = n + 3;
    long block = 3L * n_links * cols;
    double phi[SWF_MAX_LINKS], r[SWF_MAX_LINKS][2];
    swf_chain(n_links, theta, l, phi, r);
    for (long i = 0; i < n * block; i++)
        dR[i] = 0.0;
    for (int j = 1; j < n_links; j++)
        for (int m = 1; m <= j; m++) {
            double *d = dR + (m - 1) * block, jx, jy;
            centre_derivative(phi, l, j, m, &jx, &jy);
            d[(3 * j) * cols + 2] = -jy;
            d[(3 * j + 1) * cols + 2] = jx;
            for (int k = 1; k <= j; k++) {  /* d^2 r_j / d theta_k d theta_m = sum_{i >= max(k, m)} w_i (-e(phi_i)) */
                double hx = 0.0, hy = 0.0;
                for (int i = k > m ? k : m; i <= j; i++) {
                    double weight = i == j ? l : 2.0 * l;
                    hx += weight * -cos(phi[i]);
                    hy += weight * -sin(phi[i]);
                }
                d[(3 * j) * cols + 2 + k] = hx;
                d[(3 * j + 1) * cols + 2 + k] = hy;
            }
        }
}

/* The added mass at the automatic resolution (added_mass.added_mass with "bie" and tol): 0; 1 unresolved;
 * 3 when two links touch or overlap at theta (geometry.check_configuration) */
static int added_mass_auto(double b, double l, int n_links, const double *theta, double tol, double *work,
                           double *out)
{
    int nodes;
    double estimate;
    if (n_links > 1 && swf_min_clearance(b, l, n_links, theta, NULL, NULL) <= 0.0)
        return 3;
    int status = swf_choose_nodes(b, l, n_links, theta, tol, work, &nodes, &estimate);
    return status ? status : swf_added_mass(b, l, n_links, theta, nodes, work, out);
}

/* surrogate.DirectInertia.evaluate: body and fluid parts of M(Theta) ((n+3)^2 each) and dM/dtheta_m (n of
 * them) at theta from automatic-resolution solves, dM_added by fourth-order central differences of step h
 * (rad): dM_m = dR_m^T Mt R + R^T Mt dR_m + R^T dM_added_m R, Mt = M_body + M_added (generalised_mass).
 * 0; 1 when a solve is not resolved to tol; 3 when links touch at theta or at a differencing shape;
 * 2 for bad arguments. */
int swf_direct_mass(double b, double l, int n_links, const double *theta, double tol, double h, double *work,
                    double *body, double *fluid, double *d_matrix)
{
    int n = n_links - 1, modes = 3 * n_links, cols = n + 3;
    static const double steps[4] = {2.0, 1.0, -1.0, -2.0}, weights[4] = {-1.0, 8.0, -8.0, 1.0};
    double added[SWF_MAX_MODES * SWF_MAX_MODES], shifted[SWF_MAX_MODES * SWF_MAX_MODES];
    double d_added[SWF_MAX_MODES * SWF_MAX_MODES], R[SWF_MAX_MODES * (SWF_MAX_LINKS + 2)];
    double TR[SWF_MAX_MODES * (SWF_MAX_LINKS + 2)], dR[(SWF_MAX_LINKS - 1) * SWF_MAX_MODES * (SWF_MAX_LINKS + 2)];
    double m_link, J;
    if (n_links < 1 || n_links > SWF_MAX_LINKS || !(tol > 0.0) || !(h > 0.0))
        return 2;
    for (int i = 0; i < n; i++)
        if (!isfinite(theta[i]))
            return 2;
    int status = added_mass_auto(b, l, n_links, theta, tol, work, added);
    if (status)
        return status;
    swf_generalised_parts(b, l, n_links, theta, added, body, fluid);
    link_inertia(b, &m_link, &J);
    velocity_map(n_links, theta, l, R);
    velocity_map_derivatives(n_links, theta, l, dR);
    for (int a = 0; a < modes; a++)  /* TR = Mt R */
        for (int j = 0; j < cols; j++) {
            double sum = 0.0;
            for (int c = 0; c < modes; c++)
                sum += (added[a * modes + c] + (a == c ? (a % 3 == 2 ? J : m_link) : 0.0)) * R[c * cols + j];
            TR[a * cols + j] = sum;
        }
    for (int m = 0; m < n; m++) {
        double stepped[SWF_MAX_LINKS];
        for (int e = 0; e < modes * modes; e++)
            d_added[e] = 0.0;
        for (int s = 0; s < 4; s++) {  /* (-f(2h) + 8 f(h) - 8 f(-h) + f(-2h)) / 12 h */
            for (int i = 0; i < n; i++)
                stepped[i] = theta[i] + (i == m ? steps[s] * h : 0.0);
            status = added_mass_auto(b, l, n_links, stepped, tol, work, shifted);
            if (status)
                return status;
            for (int e = 0; e < modes * modes; e++)
                d_added[e] += weights[s] * shifted[e];
        }
        for (int e = 0; e < modes * modes; e++)
            d_added[e] /= 12.0 * h;
        const double *dRm = dR + (long)m * modes * cols;
        double *out = d_matrix + (long)m * cols * cols;
        for (int i = 0; i < cols; i++)
            for (int j = 0; j < cols; j++) {
                double half_ij = 0.0, half_ji = 0.0, fluid_part = 0.0;
                for (int a = 0; a < modes; a++) {
                    half_ij += dRm[a * cols + i] * TR[a * cols + j];
                    half_ji += dRm[a * cols + j] * TR[a * cols + i];
                    double inner = 0.0;
                    for (int c = 0; c < modes; c++)
                        inner += d_added[a * modes + c] * R[c * cols + j];
                    fluid_part += R[a * cols + i] * inner;
                }
                out[i * cols + j] = half_ij + half_ji + fluid_part;
            }
    }
    return 0;
}

/* The direct model with its workspace: what the motion kernel's mass callback (swk_mass_fn) is given as its
 * context by swf_direct_model_mass. `status` keeps the last swf_direct_mass status (3: contact). */
typedef struct {
    double b, l, tol, h;
    int n_links, status;
    double *work;
} swf_direct_model;

/* A direct model of n_links links (allocates its workspace); NULL when out of memory or n_links out of range */
swf_direct_model *swf_direct_model_new(double b, double l, int n_links, double tol, double h)
{
    if (n_links < 1 || n_links > SWF_MAX_LINKS)
        return NULL;
    swf_direct_model *model = malloc(sizeof *model);
    double *work = malloc(sizeof(double) * swf_added_mass_workspace(n_links));
    if (!model || !work) {
        free(model);
        free(work);
        return NULL;
    }
    *model = (swf_direct_model){b, l, tol, h, n_links, 0, work};
    return model;
}

void swf_direct_model_free(swf_direct_model *model)
{
    if (model)
        free(model->work);
    free(model);
}

int swf_direct_model_status(const swf_direct_model *model) { return model->status; }

/* swk_mass_fn over swf_direct_mass: 0, or 1 (the status kept in the model) */
int swf_direct_model_mass(void *context, const double *theta, double *body, double *fluid, double *d_matrix)
{
    swf_direct_model *model = context;
    model->status = swf_direct_mass(model->b, model->l, model->n_links, theta, model->tol, model->h, model->work,
                                    body, fluid, d_matrix);
    return model->status != 0;
}
