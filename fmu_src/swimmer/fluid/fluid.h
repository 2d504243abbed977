/* The C twins of the fluid (bie.c, mass_matrix.c, surrogate.c, geometry.c): their shared constants and the
 * functions they call of each other, declared once so that the compiler checks every call against its
 * definition. Nondimensional: lengths in a (A = 1), masses in rho pi a^2; matrices row-major. */
#ifndef SWIMMER_FLUID_H
#define SWIMMER_FLUID_H

/* pow and log bound to their old symbol versions, as kernel.c binds pow (glibc 2.29 gave both new ones; for the
 * arguments here they are the same functions), so that the library loads on glibc 2.17 and newer */
#if defined(__gnu_linux__) && defined(__x86_64__)
__asm__(".symver pow,pow@GLIBC_2.2.5");
__asm__(".symver log,log@GLIBC_2.2.5");
#endif

#define SWF_A 1.0                            /* every link's semi-axis along itself */
#define SWF_PI 3.14159265358979323846
#define SWF_MAX_LINKS 12                     /* swimmer.model.defaults.MAX_LINKS */
#define SWF_MAX_MODES (3 * SWF_MAX_LINKS)

/* geometry.c */
void swf_chain(int n_links, const double *theta, double l, double *phi, double (*centres)[2]);
double swf_min_clearance(double b, double l, int n_links, const double *theta, int *pair_i, int *pair_j);

/* bie.c */
long swf_bie_workspace(int n_links, int nodes, int upsample);
int swf_bie(double b, double l, int n_links, const double *theta, int nodes, int upsample, double *work,
            double *out);

/* mass_matrix.c */
long swf_added_mass_workspace(int n_links);
int swf_added_mass(double b, double l, int n_links, const double *theta, int nodes, double *work, double *out);
int swf_choose_nodes(double b, double l, int n_links, const double *theta, double tol, double *work, int *nodes,
                     double *estimate);
void swf_generalised_parts(double b, double l, int n_links, const double *theta, const double *added, double *body,
                           double *fluid);

#endif
