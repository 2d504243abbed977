/* The added mass of a chain of ellipses by the spectral Nystrom boundary integral method, in C.
 *
 * The same discretisation as swimmer/fluid/bie.py (its docstring derives it; docs/model.md section 4),
 * step for step: the exact self-operators of one ellipse in Fourier space, the interactions between
 * different links integrated on `upsample` times finer nodes against the trigonometric interpolant of
 * the coarse potential, one dense solve for the 3N rigid modes. It is the fluid of the FMUs that carry
 * no Python (an FMU must solve where the Python core's surrogate is not at hand); tests/test_bie_c.py
 * holds it to bie.py to round-off. The two differ only in the order of their sums: numpy's FFT
 * truncation is a matrix product here (W below), its LU is LAPACK's.
 *
 * Nondimensional: lengths in a (the semi-axis along each link, A = 1), rho = 1/pi (rho pi a^2 = 1).
 * Nothing here allocates: the caller gives a workspace of swf_bie_workspace(...) doubles.
 */
#include <math.h>
#include <stddef.h>

/* pow and log bound to their old symbol versions, as kernel.c binds pow (glibc 2.29 gave both new ones; for
 * the finite positive arguments here they are the same functions), so that the library loads on glibc 2.17 */
#if defined(__gnu_linux__) && defined(__x86_64__)
__asm__(".symver pow,pow@GLIBC_2.2.5");
__asm__(".symver log,log@GLIBC_2.2.5");
#endif

#define SWF_A 1.0
#define SWF_PI 3.14159265358979323846
#define SWF_RHO (1.0 / SWF_PI)

/* doubles of workspace that swf_bie needs for n_links links, `nodes` nodes per link, `upsample` */
long swf_bie_workspace(int n_links, int nodes, int upsample)
{
    long q = nodes, f = (long)upsample * nodes, size = (long)n_links * nodes, modes = 3L * n_links;
    return 2 * q * q                      /* self-operators D, S */
           + n_links * q * 5              /* coarse nodes: points (2), gamma (3) */
           + n_links * f * 7              /* fine nodes: points (2), hn (2), gamma (3) */
           + f * q + f                    /* interpolation W (f x q), one kernel row */
           + size * size + size * modes   /* the system and its right-hand sides */
           + size;                        /* pivots */
}

/* Nodes y_j(t_k), n |dy/dt| and gamma_alpha = (n_x, n_y, rotation) |dy/dt| of every link (bie.boundary_nodes) */
static void boundary_nodes(double b, double l, int n_links, const double *theta, int nodes, double *points,
                           double *hn, double *gamma)
{
    double phi = 0.0, cx = 0.0, cy = 0.0;
    for (int j = 0; j < n_links; j++) {
        if (j > 0) {  /* r_j = r_{j-1} + l e(phi_{j-1}) + l e(phi_j) */
            double previous = phi;
            phi += theta[j - 1];
            cx += l * cos(previous) + l * cos(phi);
            cy += l * sin(previous) + l * sin(phi);
        }
        double cp = cos(phi), sp = sin(phi);
        for (int k = 0; k < nodes; k++) {
            double t = 2.0 * SWF_PI * k / nodes, c = cos(t), s = sin(t);
            double lx = SWF_A * c, ly = b * s, hx = b * c, hy = SWF_A * s;
            double *p = points + 2 * ((long)j * nodes + k), *g = gamma + 3 * ((long)j * nodes + k);
            p[0] = cx + cp * lx - sp * ly;
            p[1] = cy + sp * lx + cp * ly;
            g[0] = cp * hx - sp * hy;
            g[1] = sp * hx + cp * hy;
            g[2] = (SWF_A * SWF_A - b * b) * s * c;
            if (hn) {
                hn[2 * ((long)j * nodes + k)] = g[0];
                hn[2 * ((long)j * nodes + k) + 1] = g[1];
            }
        }
    }
}

/* The exact double- and single-layer matrices of one ellipse on `nodes` nodes (bie._self_operators) */
static void self_operators(double b, int nodes, double *D, double *S, double *scratch)
{
    double q = (SWF_A - b) / (SWF_A + b), *d_vec = scratch, *s_minus = scratch + nodes, *s_plus = scratch + 2 * nodes;
    int half = nodes / 2;
    double q_half = pow(q, half);
    for (int s = 0; s < nodes; s++) {
        double t = 2.0 * SWF_PI * s / nodes, nyquist = (s % 2) ? -1.0 : 1.0;
        double dv = 0.0, sm = 0.0, sp = 0.0, qm = 1.0;
        for (int m = 1; m < half; m++) {
            double c = cos(m * t);
            qm *= q;
            dv += c * qm;
            sm += c / m;
            sp += c * qm / m;
        }
        d_vec[s] = 0.5 + dv + 0.5 * q_half * nyquist;
        s_minus[s] = -sm - nyquist / nodes;
        s_plus[s] = -sp - q_half * nyquist / nodes;
    }
    double log_term = log(0.5 * (SWF_A + b));
    for (int k = 0; k < nodes; k++)
        for (int m = 0; m < nodes; m++) {
            D[(long)k * nodes + m] = d_vec[(k + m) % nodes] / nodes;
            S[(long)k * nodes + m] = (log_term + s_minus[(k - m + nodes) % nodes] + s_plus[(k + m) % nodes]) / nodes;
        }
}

/* W[f][q]: the weight of fine sample f in coarse value q of the band-limited restriction (bie._restrict):
 * (1/Q) (1 + 2 sum_{0<m<Q/2} cos(2 pi m d) + cos(pi Q d)), d = q/Q - f/F = (q U - f) / F, so that it
 * depends on (q U - f) mod F alone: those F weights first (in `shift`), then the matrix */
static void restriction(int nodes, int upsample, double *W, double *shift)
{
    int half = nodes / 2, fine = upsample * nodes;
    for (int s = 0; s < fine; s++) {
        double d = (double)s / fine, sum = 1.0;
        for (int m = 1; m < half; m++)
            sum += 2.0 * cos(2.0 * SWF_PI * m * d);
        sum += cos(SWF_PI * nodes * d);
        shift[s] = sum / nodes;
    }
    for (int f = 0; f < fine; f++)
        for (int q = 0; q < nodes; q++)
            W[(long)f * nodes + q] = shift[((long)q * upsample - f + fine) % fine];
}

/* LU with partial pivoting of the size x size system A, applied to its `width` right-hand sides X in place
 * (X becomes the solution). 0, or 1 when a pivot is exactly zero. */
static int solve(int size, double *A, int width, double *X, double *pivots)
{
    for (int k = 0; k < size; k++) {
        int p = k;
        double best = fabs(A[(long)k * size + k]);
        for (int i = k + 1; i < size; i++)
            if (fabs(A[(long)i * size + k]) > best) {
                best = fabs(A[(long)i * size + k]);
                p = i;
            }
        if (best == 0.0)
            return 1;
        pivots[k] = p;
        if (p != k) {
            for (int j = 0; j < size; j++) {
                double t = A[(long)k * size + j];
                A[(long)k * size + j] = A[(long)p * size + j];
                A[(long)p * size + j] = t;
            }
            for (int j = 0; j < width; j++) {
                double t = X[(long)k * width + j];
                X[(long)k * width + j] = X[(long)p * width + j];
                X[(long)p * width + j] = t;
            }
        }
        const double *row_k = A + (long)k * size, *x_k = X + (long)k * width;
        for (int i = k + 1; i < size; i++) {
            double *row_i = A + (long)i * size, factor = row_i[k] / row_k[k];
            if (factor == 0.0)
                continue;
            row_i[k] = factor;
            for (int j = k + 1; j < size; j++)
                row_i[j] -= factor * row_k[j];
            double *x_i = X + (long)i * width;
            for (int j = 0; j < width; j++)
                x_i[j] -= factor * x_k[j];
        }
    }
    for (int k = size - 1; k >= 0; k--) {
        double *x_k = X + (long)k * width;
        for (int i = k + 1; i < size; i++) {
            double a = A[(long)k * size + i];
            const double *x_i = X + (long)i * width;
            for (int j = 0; j < width; j++)
                x_k[j] -= a * x_i[j];
        }
        for (int j = 0; j < width; j++)
            x_k[j] /= A[(long)k * size + k];
    }
    return 0;
}

/* The raw discrete added mass (3N x 3N, row-major, ordered u_0, v_0, Omega_0, u_1, ..; not symmetrised: its
 * asymmetry measures the discretisation error) of n_links links of aspect ratio b, centre-to-hinge distance l,
 * shape theta (n_links - 1 angles, rad), with `nodes` (even, >= 8) nodes per link and interactions on
 * `upsample` times as many (bie.added_mass_bie). 0, 1 for a singular system (links overlapping), 2 for bad
 * arguments. */
int swf_bie(double b, double l, int n_links, const double *theta, int nodes, int upsample, double *work,
            double *out)
{
    if (n_links < 1 || nodes < 8 || nodes % 2 || upsample < 1 || !(b > 0.0) || !(l > 0.0))
        return 2;
    int fine = upsample * nodes, size = n_links * nodes, modes = 3 * n_links;
    double *d_self = work, *s_self = d_self + (long)nodes * nodes;
    double *points = s_self + (long)nodes * nodes, *gamma = points + 2L * n_links * nodes;
    double *points_f = gamma + 3L * n_links * nodes, *hn_f = points_f + 2L * n_links * fine;
    double *gamma_f = hn_f + 2L * n_links * fine, *W = gamma_f + 3L * n_links * fine, *row = W + (long)fine * nodes;
    double *D = row + fine, *rhs = D + (long)size * size, *pivots = rhs + (long)size * modes;

    self_operators(b, nodes, d_self, s_self, D);  /* (D as scratch, before it is filled) */
    boundary_nodes(b, l, n_links, theta, nodes, points, NULL, gamma);
    boundary_nodes(b, l, n_links, theta, fine, points_f, hn_f, gamma_f);
    if (n_links > 1)
        restriction(nodes, upsample, W, row);
    for (int i = 0; i < n_links; i++)
        for (int q = 0; q < nodes; q++) {
            long r = (long)i * nodes + q;
            double x0 = points[2 * r], x1 = points[2 * r + 1];
            for (int j = 0; j < n_links; j++) {
                double *d_row = D + r * size + (long)j * nodes, *rhs_row = rhs + r * modes + 3 * j;
                if (i == j) {
                    for (int a = 0; a < 3; a++) {
                        double sum = 0.0;
                        for (int m = 0; m < nodes; m++)
                            sum += s_self[(long)q * nodes + m] * gamma[3 * ((long)j * nodes + m) + a];
                        rhs_row[a] = sum;
                    }
                    for (int m = 0; m < nodes; m++)
                        d_row[m] = d_self[(long)q * nodes + m];
                    continue;
                }
                double g0 = 0.0, g1 = 0.0, g2 = 0.0;
                for (int f = 0; f < fine; f++) {
                    long y = (long)j * fine + f;
                    double dx = points_f[2 * y] - x0, dy = points_f[2 * y + 1] - x1, r2 = dx * dx + dy * dy;
                    row[f] = (dx * hn_f[2 * y] + dy * hn_f[2 * y + 1]) / r2;
                    double half_log = 0.5 * log(r2);
                    g0 += half_log * gamma_f[3 * y];
                    g1 += half_log * gamma_f[3 * y + 1];
                    g2 += half_log * gamma_f[3 * y + 2];
                }
                rhs_row[0] = g0 / fine;
                rhs_row[1] = g1 / fine;
                rhs_row[2] = g2 / fine;
                for (int m = 0; m < nodes; m++)
                    d_row[m] = 0.0;
                for (int f = 0; f < fine; f++) {
                    double v = row[f];
                    const double *w = W + (long)f * nodes;
                    for (int m = 0; m < nodes; m++)
                        d_row[m] += v * w[m];
                }
                for (int m = 0; m < nodes; m++)
                    d_row[m] /= fine;
            }
            D[r * size + r] += 0.5;
        }
    if (solve(size, D, modes, rhs, pivots))
        return 1;
    double weight = -SWF_RHO * (2.0 * SWF_PI / nodes);
    for (int i = 0; i < n_links; i++)
        for (int a = 0; a < 3; a++)
            for (int m = 0; m < modes; m++) {
                double sum = 0.0;
                for (int q = 0; q < nodes; q++)
                    sum += gamma[3 * ((long)i * nodes + q) + a] * rhs[((long)i * nodes + q) * modes + m];
                out[(long)(3 * i + a) * modes + m] = weight * sum;
            }
    return 0;
}
