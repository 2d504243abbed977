/* The added mass of a chain of ellipses by the spectral Nystrom boundary integral method, in C.
 *
 * The same discretisation as swimmer/fluid/bie.py (its docstring derives it; docs/model.md section 4),
 * step for step: the exact self-operators of one ellipse in Fourier space, the interactions between
 * different links integrated on `upsample` times finer nodes against the trigonometric interpolant of
 * the coarse potential (a kernel row's band-limited restriction, by FFT as numpy does it), one dense solve
 * for the 3N rigid modes. It is the fluid of the FMUs that carry
 * no Python (an FMU must solve where the Python core's surrogate is not at hand); tests/test_fluid_c.py
 * holds it to bie.py to round-off. The two differ only in the order of their sums (numpy's FFT
 * is pocketfft, its LU is LAPACK's).
 *
 * Nondimensional: lengths in a (the semi-axis along each link, A = 1), rho = 1/pi (rho pi a^2 = 1).
 * Nothing here allocates: the caller gives a workspace of swf_bie_workspace(...) doubles.
 */
#include <math.h>
#include <stddef.h>

#include "fluid.h"

#define SWF_RHO (1.0 / SWF_PI)

/* doubles of workspace that swf_bie needs for n_links links, `nodes` nodes per link, `upsample` */
long swf_bie_workspace(int n_links, int nodes, int upsample)
{
    long q = nodes, f = (long)upsample * nodes, size = (long)n_links * nodes, modes = 3L * n_links;
    return 2 * q * q                      /* self-operators D, S */
           + n_links * q * 5              /* coarse nodes: points (2), gamma (3) */
           + n_links * f * 7              /* fine nodes: points (2), hn (2), gamma (3) */
           + 2 * f + 2 * q                /* e^(-2 pi i k / F), e^(2 pi i k / Q) */
           + 6 * f                        /* two kernel rows as one complex row, its transform, the FFT's scratch */
           + size * size + size * modes   /* the system and its right-hand sides */
           + size;                        /* pivots */
}

/* Nodes y_j(t_k), n |dy/dt| and gamma_alpha = (n_x, n_y, rotation) |dy/dt| of every link (bie.boundary_nodes) */
static void boundary_nodes(double b, double l, int n_links, const double *theta, int nodes, double *points,
                           double *hn, double *gamma)
{
    double phi = 0.0, cx = 0.0, cy = 0.0;
    for (int j = 0; j < n_links; j++) {
        if (j > 0) {  /* r_j = r_{j-1} + (l e(phi_{j-1}) + l e(phi_j)): swf_chain sums in another order */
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

/* The discrete Fourier transform X_k = sum_t x_t w^(k t) of the n complex values x (interleaved re, im;
 * `stride` complex values apart) into out (n contiguous), w = twiddle[N / n]: `twiddle` holds w_N^k for
 * k < N (e^(-2 pi i k / N) forwards, e^(+2 pi i k / N) backwards), n divides N. Mixed-radix Cooley-Tukey,
 * the smallest prime factor first: radix 2 and 3 in place (the node counts the solver uses are 2^a 3^b),
 * another prime summed directly through `scratch` (room for n complex values). */
static void fft(int n, const double *x, int stride, double *out, const double *twiddle, int N, double *scratch)
{
    if (n == 1) {
        out[0] = x[0];
        out[1] = x[1];
        return;
    }
    int radix = 2;
    while (n % radix)
        radix++;
    int m = n / radix;
    for (int j = 0; j < radix; j++)
        fft(m, x + 2L * j * stride, stride * radix, out + 2L * j * m, twiddle, N, scratch);
    long step = N / n;
    if (radix == 2) {
        for (int k = 0; k < m; k++) {
            double *a = out + 2 * k, *b = out + 2 * (k + m);
            const double *w = twiddle + 2 * step * k;
            double br = b[0] * w[0] - b[1] * w[1], bi = b[0] * w[1] + b[1] * w[0];
            b[0] = a[0] - br;
            b[1] = a[1] - bi;
            a[0] += br;
            a[1] += bi;
        }
        return;
    }
    if (radix == 3) {
        const double *w3 = twiddle + 2 * (step * m);  /* w_3 = w_n^m */
        for (int k = 0; k < m; k++) {
            double *a = out + 2 * k, *b = out + 2 * (k + m), *c = out + 2 * (k + 2 * m);
            const double *w1 = twiddle + 2 * step * k, *w2 = twiddle + 2 * ((2 * step * k) % N);
            double br = b[0] * w1[0] - b[1] * w1[1], bi = b[0] * w1[1] + b[1] * w1[0];
            double cr = c[0] * w2[0] - c[1] * w2[1], ci = c[0] * w2[1] + c[1] * w2[0];
            /* X_s = a + w3^s b + w3^(2s) c: with w3 = -1/2 + i sin, w3^2 = conj(w3) */
            double sr = br + cr, si = bi + ci, dr = br - cr, di = bi - ci, half_r = a[0] - 0.5 * sr,
                   half_i = a[1] - 0.5 * si, sine = w3[1];
            a[0] += sr;
            a[1] += si;
            b[0] = half_r - sine * di;
            b[1] = half_i + sine * dr;
            c[0] = half_r + sine * di;
            c[1] = half_i - sine * dr;
        }
        return;
    }
    for (int k = 0; k < m; k++)
        for (int s = 0; s < radix; s++) {
            int t = k + m * s;
            double re = 0.0, im = 0.0;
            for (int j = 0; j < radix; j++) {
                long w = (step * j * t) % N;
                double yr = out[2L * (j * m + k)], yi = out[2L * (j * m + k) + 1];
                re += yr * twiddle[2 * w] - yi * twiddle[2 * w + 1];
                im += yr * twiddle[2 * w + 1] + yi * twiddle[2 * w];
            }
            scratch[2 * t] = re;
            scratch[2 * t + 1] = im;
        }
    for (int t = 0; t < 2 * n; t++)
        out[t] = scratch[t];
}

/* The band-limited restriction of two real kernel rows a, b (F = U Q fine samples each, packed as a + i b in
 * `packed`, overwritten) to Q coarse values each (bie._restrict: numpy's rfft truncated to the modes m <= Q/2,
 * then irfft with n = Q, the Nyquist mode's real part only), divided by F, into out_a and out_b: the forward
 * transform of the pair, each row's modes split off (A_m = (Z_m + conj Z_{F-m}) / 2, B_m = (Z_m - conj
 * Z_{F-m}) / 2i), extended Hermitian to Q modes and packed again as A + i B, and one backward transform. */
static void restrict_pair(int nodes, int fine, double *packed, double *spectrum, double *scratch,
                          const double *forward, const double *backward, double *out_a, double *out_b)
{
    fft(fine, packed, 1, spectrum, forward, fine, scratch);
    int half = nodes / 2;
    for (int m = 0; m <= half; m++) {
        int back = m ? fine - m : 0;
        double zr = spectrum[2 * m], zi = spectrum[2 * m + 1], cr = spectrum[2 * back], ci = -spectrum[2 * back + 1];
        double ar = 0.5 * (zr + cr), ai = 0.5 * (zi + ci), br = 0.5 * (zi - ci), bi = -0.5 * (zr - cr);
        if (m == half)
            ai = bi = 0.0;
        packed[2 * m] = ar - bi;  /* A_m + i B_m */
        packed[2 * m + 1] = ai + br;
        if (m > 0 && m < half) {  /* mode Q - m: conj A_m + i conj B_m */
            packed[2 * (nodes - m)] = ar + bi;
            packed[2 * (nodes - m) + 1] = br - ai;
        }
    }
    fft(nodes, packed, 1, spectrum, backward, nodes, scratch);
    double scale = 1.0 / ((double)nodes * fine);
    for (int q = 0; q < nodes; q++) {
        out_a[q] = spectrum[2 * q] * scale;
        out_b[q] = spectrum[2 * q + 1] * scale;
    }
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
    double *gamma_f = hn_f + 2L * n_links * fine, *forward = gamma_f + 3L * n_links * fine;
    double *backward = forward + 2L * fine, *packed = backward + 2L * nodes, *spectrum = packed + 2L * fine;
    double *scratch = spectrum + 2L * fine, *D = scratch + 2L * fine, *rhs = D + (long)size * size;
    double *pivots = rhs + (long)size * modes;

    self_operators(b, nodes, d_self, s_self, D);  /* (D as scratch, before it is filled) */
    boundary_nodes(b, l, n_links, theta, nodes, points, NULL, gamma);
    boundary_nodes(b, l, n_links, theta, fine, points_f, hn_f, gamma_f);
    for (int k = 0; k < fine; k++) {
        forward[2 * k] = cos(2.0 * SWF_PI * k / fine);
        forward[2 * k + 1] = -sin(2.0 * SWF_PI * k / fine);
    }
    for (int k = 0; k < nodes; k++) {
        backward[2 * k] = cos(2.0 * SWF_PI * k / nodes);
        backward[2 * k + 1] = sin(2.0 * SWF_PI * k / nodes);
    }
    for (int i = 0; i < n_links; i++)
        for (int j = 0; j < n_links; j++) {
            if (i == j) {  /* the exact self-interaction */
                for (int q = 0; q < nodes; q++) {
                    long r = (long)i * nodes + q;
                    for (int a = 0; a < 3; a++) {
                        double sum = 0.0;
                        for (int m = 0; m < nodes; m++)
                            sum += s_self[(long)q * nodes + m] * gamma[3 * ((long)j * nodes + m) + a];
                        rhs[r * modes + 3 * j + a] = sum;
                    }
                    for (int m = 0; m < nodes; m++)
                        D[r * size + (long)j * nodes + m] = d_self[(long)q * nodes + m];
                }
                continue;
            }
            for (int q = 0; q < nodes; q += 2) {  /* two rows at a time: one complex FFT */
                for (int half = 0; half < 2; half++) {
                    long r = (long)i * nodes + q + half;
                    double x0 = points[2 * r], x1 = points[2 * r + 1], g0 = 0.0, g1 = 0.0, g2 = 0.0;
                    for (int f = 0; f < fine; f++) {
                        long y = (long)j * fine + f;
                        double dx = points_f[2 * y] - x0, dy = points_f[2 * y + 1] - x1, r2 = dx * dx + dy * dy;
                        packed[2 * f + half] = (dx * hn_f[2 * y] + dy * hn_f[2 * y + 1]) / r2;
                        double half_log = 0.5 * log(r2);
                        g0 += half_log * gamma_f[3 * y];
                        g1 += half_log * gamma_f[3 * y + 1];
                        g2 += half_log * gamma_f[3 * y + 2];
                    }
                    rhs[r * modes + 3 * j] = g0 / fine;
                    rhs[r * modes + 3 * j + 1] = g1 / fine;
                    rhs[r * modes + 3 * j + 2] = g2 / fine;
                }
                long r = (long)i * nodes + q;
                restrict_pair(nodes, fine, packed, spectrum, scratch, forward, backward, D + r * size + (long)j * nodes,
                              D + (r + 1) * size + (long)j * nodes);
            }
        }
    for (long r = 0; r < size; r++)
        D[r * size + r] += 0.5;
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
