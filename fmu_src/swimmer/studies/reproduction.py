"""Jing & Kanso (2012), claim by claim against this code: the page ``docs/reproduction.md``.

``reproduction_page(claims)`` computes the page's Markdown lines; ``python -m swimmer.studies.pages --only
reproduction`` writes it (its cost is in ``pages.PAGES``; the page is the same with the fluid data cached and
from an empty cache). Every number of "ours" is computed here, by the package's functions, in that run; the page
says which function or command gives each. The paper is cited by section, paragraph, equation and figure
(``PAPER``); its claims are numbered as in ``docs/paper_claims.md`` (C: claims, I: inconsistencies), whose
text ``claims`` is. Every id of that list gets a verdict here, or no page is made. The model is
``docs/model.md``: it is never adjusted to match the paper, so a disagreement is a finding.
"""

from __future__ import annotations

import math
import re

import numpy as np
from scipy import ndimage

from ..fluid.added_mass import added_mass
from ..fluid.bie import added_mass_bie
from ..fluid.mass_matrix import velocity_map
from ..model.defaults import PAPER_B, PAPER_K, PAPER_T_END, PAPER_THETA1, RTOL, L, link_inertia
from ..model.geometry import body_length
from ..model.state import StateLayout
from ..motion.equations import Swimmer
from ..motion.integrator import simulate
from ..stability import linear, maps

#: the paper, as the pages cite it
PAPER = ('F. Jing and E. Kanso, *Effects of body elasticity on stability of underwater locomotion*, '
         'J. Fluid Mech. 690, 461-473 (2012), [doi:10.1017/jfm.2011.447](https://doi.org/10.1017/jfm.2011.447)')
PANELS = (8, 16, 32, 64, 128, 256, 512)
PAPER_MODE = np.array([0, 0, -0.192, 0.257, -0.214]) + 1j * np.array([0, 0, 0, -0.114, 0])  # xi1 + i eta1
PERTURBATIONS = (0.1, 0.01, 0.001)  #: theta1(0) of the runs that test the paper's "small" perturbation
VOLUME_STEP = 0.02  #: b and k step of the three-link volume searched for the travelling-wave region
AGREES, DISAGREES, PARTLY = "agrees", "**disagrees**", "partly"
SAME, DIFFERS, UNCHECKABLE = "same model", "differs by definition", "not checkable here"
VERDICTS = ("agrees", "disagrees", "partly", SAME, DIFFERS, "informs", UNCHECKABLE)  #: the words a verdict starts with


class Page:
    """The page's Markdown lines, and the verdict each claim id got in each section."""

    def __init__(self):
        self.lines: list[str] = []
        self.verdicts: dict[str, list[tuple[str, str]]] = {}
        self.section_title = ""

    def section(self, title: str) -> None:
        self.section_title = title
        self.lines += [f"## {title}", ""]

    def text(self, *paragraphs: str) -> None:
        for p in paragraphs:
            self.lines += [p, ""]

    def table(self, header, rows) -> None:
        self.lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        self.lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows] + [""]

    def claims(self, rows) -> None:
        """A table of claims: each row ``(ids, claim, paper, ours, verdict, from)``, ``ids`` like ``"C33, C54"``."""
        for ids, *_, v, _src in rows:
            for cid in re.findall(r"[CI]\d+", ids):
                self.verdicts.setdefault(cid, []).append((v, self.section_title))
        self.table(["claim", "what the paper says", "paper", "ours", "verdict", "from"], rows)


def state_verdict(stable: bool) -> str:
    return "stable" if stable else "unstable"


def slowest_frequency(b: float, k: float, method: str = "bie") -> float:
    """The smallest nonzero |Im lambda| of the two-link coast (the paper's mu_1)."""
    return linear.analyse(linear.jacobian(linear.coast_data(b, L, 2, method), [k])).frequency


def paper_run(b: float, k: float, theta1: float = PAPER_THETA1):
    """One two-link run from eta0 = (1, 0, 0, theta1, 0) to t = 80 (what ``swimmer paper-runs`` does)."""
    swimmer = Swimmer(b, [k], L)
    return simulate(swimmer, swimmer.state(theta=[theta1]), PAPER_T_END, 0.01)


def linear_example(page: Page) -> None:
    mu = {b: slowest_frequency(b, 0.35) for b in PAPER_B}
    panel_mu = {p: slowest_frequency(0.1, 0.35, f"panels:{p}") for p in PANELS}
    stab = linear.analyse(linear.jacobian(linear.coast_data(0.1, L, 2), [0.35]))
    ratio = PAPER_MODE[4] / PAPER_MODE[3]
    ours = stab.mode / stab.mode[3]
    ev = stab.eigenvalues[np.argsort(np.abs(stab.eigenvalues.imag))]
    page.section("Two links: the linear example (b = 0.1, k = 0.35)")
    page.claims([
        ["C83", "the slower frequency mu_1 (§4 ¶6)", "0.205", f"{mu[0.1]:.4f} (at b = 0.2: {mu[0.2]:.4f})",
         DISAGREES, "`linear.jacobian`, `swimmer stability --links 2 --b 0.1 --k 0.35`"],
        ["C84, I5", "the mode xi_1 + i eta_1 (§4 ¶6)", "(0, 0, -0.192 + 0i, 0.257 - 0.114i, -0.214 + 0i)",
         "(" + ", ".join(f"{v.real:.3f}{v.imag:+.3f}i" for v in ours) + "), scaled to theta_1 = 1",
         DISAGREES + ": not an eigenvector (below)", "`linear.analyse`"],
        ["C80", "the coast is linearly stable there (§4 ¶6)", "stable", state_verdict(stab.stable), AGREES,
         "`linear.analyse`"],
        ["C81", "lambda_1 = 0 and two imaginary pairs +-i mu_1, +-i mu_2, mu_1 <= mu_2 (§4 ¶6)", "shape only",
         f"{abs(ev[0]):.0e}, +-{ev[1].imag:.5f}i, +-{ev[3].imag:.5f}i; largest abs(Re) "
         f"{np.abs(stab.eigenvalues.real).max():.0e} (tolerance {stab.tolerance:.0e})", AGREES, "`linear.analyse`"],
        ["C82", "mu_1 and mu_2 are the natural frequencies; the smaller one gives the dominant mode (§4 ¶6)",
         "definition", "the same definition: `Stability.frequency` and `.mode` are the smallest nonzero abs(Im lambda) "
         "and its eigenvector", SAME, "`linear.analyse`"],
        ["C11, C85", "the dominant mode is bending: the two ellipses oscillate symmetrically about the hinge "
         "(§1 ¶2, §4 ¶6, fig. 7)", "bending", "bending: two equal links have one shape angle, and relative to the "
         "mean heading beta_0 + theta_1/2 they turn by -theta_1/2 and +theta_1/2, symmetric for every mode",
         AGREES, "`maps.mode_type`"],
    ])
    page.text("**Is the printed mode an eigenvector at all?** In the state `(u, v, Omega, theta, thetadot)` the row "
              "`d theta/dt = thetadot` makes every eigenvector with `lambda = i mu` satisfy `thetadot = i mu theta`. "
              f"The printed vector has `thetadot / theta = {ratio.real:.4f}{ratio.imag:+.4f}i`, whose real part is "
              "not zero: it is an eigenvector for no real `mu` (whatever the normalisation or phase). Ours: "
              f"`thetadot / theta = {ours[4].real:.1e}{ours[4].imag:+.5f}i`, that is `i mu`.",
              "**Hypothesis: the paper's low-order panel method.** mu_1 at b = 0.1, k = 0.35 with "
              "`--added-mass panels:P` (Hess-Smith, P panels per link):")
    page.table(["P", *map(str, PANELS), "spectral"],
               [["mu_1", *(f"{panel_mu[p]:.4f}" for p in PANELS), f"{mu[0.1]:.4f}"]])
    near = min(PANELS, key=lambda p: abs(panel_mu[p] - 0.205))
    page.text(f"No panel count gives 0.205 (the nearest, P = {near}, gives {panel_mu[near]:.4f}); the panel "
              "results converge to the spectral value. The text's b does not explain it either (b = 0.2 gives "
              f"{mu[0.2]:.4f}). **Unexplained.**")


def nonlinear_runs(page: Page) -> None:
    rows, runs = [], {}
    for b in PAPER_B:
        for k in PAPER_K:
            st = linear.analyse(linear.jacobian(linear.coast_data(b, L, 2), [k]))
            runs[b, k, PAPER_THETA1] = traj = paper_run(b, k)
            theta, beta = traj.columns()["theta1"], traj.columns()["beta"]
            rows.append([f"{b:g}", f"{k:g}", state_verdict(st.stable), f"{st.max_real:.4f}",
                         f"{np.abs(theta).max():.3f}", f"{np.abs(beta).max():.3f}",
                         f"{np.abs(theta[len(theta) // 2:]).max():.3f}"])
    page.section("Two links: the nonlinear runs")
    page.text("The paper runs `eta0 = (1, 0, 0, 0.1, 0)` to t = 80 at k = 0.2, 0.35, 0.5 (C51-C66, §4 ¶4) and "
              "describes k = 0.35 as bounded, k = 0.2 as unstable with large deformation and k = 0.5 as tumbling. "
              "Its text says b = 0.1, its captions b = 0.2 (C52, C53, I1). Ours, both (`swimmer paper-runs`; "
              f"DOP853, rtol {RTOL:g}; linear verdict from `linear.analyse`):")
    page.table(["b", "k", "linear verdict", "max Re lambda", "max abs(theta1)", "max abs(beta)",
                "max abs(theta1), second half"], rows)
    for theta1 in PERTURBATIONS[1:]:
        for k in PAPER_K:
            runs[0.2, k, theta1] = paper_run(0.2, k, theta1)
    size_rows = []
    for k in PAPER_K:
        row = [f"{k:g}"]
        for theta1 in PERTURBATIONS:
            c = runs[0.2, k, theta1].columns()
            row.append(f"{np.abs(c['beta']).max():.3f} / {np.abs(c['theta1']).max() / theta1:.1f} / "
                       f"{abs(c['y'][-1]):.2f}")
        size_rows.append(row)
    page.text("**Hypothesis: the perturbation is not small.** At the captions' b = 0.2, each k from three "
              "perturbations theta1(0) (t = 80); each cell: max abs(beta) (rad) / max abs(theta1) over theta1(0) / "
              "abs(y) at t = 80 (the lateral distance travelled, units a):")
    page.table(["k", *(f"theta1(0) = {t:g}" for t in PERTURBATIONS)], size_rows)

    c = {key: traj.columns() for key, traj in runs.items()}
    soft, mid, stiff = (c[0.2, k, PAPER_THETA1] for k in PAPER_K)
    small = {k: c[0.2, k, PERTURBATIONS[1]] for k in PAPER_K}
    mid_traj = runs[0.2, 0.35, PAPER_THETA1]
    drift = mid_traj.drift(body_length(2, L))
    cons = mid_traj.conserved
    kinetic = cons.T_body + cons.T_fluid
    share = {k: float(np.max(runs[0.2, k, PAPER_THETA1].conserved.V / runs[0.2, k, PAPER_THETA1].conserved.E))
             for k in PAPER_K}
    low, high = maps.stable_intervals(0.2, 2)[0]
    soft_rate = linear.analyse(linear.jacobian(linear.coast_data(0.2, L, 2), [0.2])).max_real
    low1 = maps.stable_intervals(0.1, 2)[0][0]
    page.claims([
        ["C51, C53", "eta0 = (1, 0, 0, 0.1, 0), t to 80 (§4 ¶4, captions of figs. 3-5)", "setup",
         "the same (`swimmer paper-runs`, `defaults.PAPER_*`); pose at the origin, U = 1 (C102: the paper does not "
         "say)", SAME, "`swimmer paper-runs`"],
        ["C52, C53, I1", "text b = 0.1, captions b = 0.2", "b = 0.1 or 0.2", "only b = 0.2 gives the narrated "
         "verdicts (table above: at b = 0.1, k = 0.2 is linearly stable)", AGREES + " at the captions' b = 0.2",
         "`linear.analyse`"],
        ["C56, C57, C58", "k = 0.35 stays close to the equilibrium, theta1 and beta bounded (§4 ¶4)",
         "close, bounded", f"theta1(0) = 0.1: **not close**: beta reaches {np.abs(mid['beta']).max():.2f} rad, "
         f"abs(y) = {abs(mid['y'][-1]):.1f} at t = 80; theta1(0) = 0.01: close (beta within "
         f"{np.abs(small[0.35]['beta']).max():.3f} rad)", PARTLY + ": only for a smaller perturbation",
         "`swimmer paper-runs`, table above"],
        ["C59, C60", "k = 0.2 (soft) leaves the equilibrium, large theta1 and beta; linearly unstable (§4 ¶4)",
         "unstable", f"unstable (max Re lambda {soft_rate:.4f} at b = 0.2); theta1 to "
         f"{np.abs(soft['theta1']).max():.2f}, beta to {np.abs(soft['beta']).max():.2f} rad", AGREES,
         "`linear.analyse`, `swimmer paper-runs`"],
        ["C61", "k = 0.2: V comparable to the kinetic energy (§4 ¶4)", "comparable",
         f"V reaches {share[0.2]:.0%} of E, twice the kinetic energy then (k = 0.35: {share[0.35]:.0%}, "
         f"k = 0.5: {share[0.5]:.0%})", AGREES, "`Trajectory.conserved`"],
        ["C62, C63", "k = 0.5 (stiff) tumbles; theta1 small next to beta (§4 ¶4)", "tumbling",
         f"unstable; theta1 to {np.abs(stiff['theta1']).max():.2f}, beta to {np.abs(stiff['beta']).max():.2f} rad "
         f"(theta1(0) = 0.01: beta to {np.abs(small[0.5]['beta']).max():.2f} rad, theta1 to "
         f"{np.abs(small[0.5]['theta1']).max():.2f})", AGREES, "`swimmer paper-runs`"],
        ["C64", "the larger k, the more rigid the body (§4 ¶4)", "qualitative",
         "max abs(theta1) falls with k: " + ", ".join(f"{np.abs(c[0.2, k, PAPER_THETA1]['theta1']).max():.2f}"
                                                       for k in PAPER_K), AGREES, "`swimmer paper-runs`"],
        ["C65", "similar results for other perturbations (§4 ¶4, not shown)", "not shown",
         "theta1(0) = 0.01 and 0.001 separate the three cases as the linear verdicts do; 0.1 does not (k = 0.35 "
         "departs too)", PARTLY, "table above"],
        ["C66", "implied: 0.2 < k_min(b) < 0.35 < k_max(b) < 0.5", "implied",
         f"b = 0.2: stable k in ({low:.4f}, {high:.4f}): holds; b = 0.1: k_min = {low1:.4f} < 0.2: fails",
         AGREES + " at b = 0.2", "`maps.stable_intervals`"],
        ["C33, C54", "E = T_B + T_F + V is conserved (§3 ¶4, §4 ¶4)", "constant",
         f"relative drift {drift['E']:.0e} over t = 80 (b = 0.2, k = 0.35, theta1(0) = 0.1, rtol {RTOL:g})",
         AGREES, "`Trajectory.drift`; tests/test_dynamics_conservation.py"],
        ["C55, C97", "kinetic and potential energy are exchanged, and shape with translation and rotation "
         "(§4 ¶4, §5 (i))", "qualitative", f"at k = 0.35 the kinetic energy varies by "
         f"{np.ptp(kinetic) / cons.E[0]:.1e} E and V by {np.ptp(cons.V) / cons.E[0]:.1e} E "
         "(equal and opposite), while u, v, Omega and theta1 oscillate", AGREES, "`Trajectory.conserved`"],
        ["C42, C69", "nonlinear runs as evidence; linear stability need not mean nonlinear stability (§4 ¶1, §4 ¶5)",
         "method", "both are computed here; and the runs show the caveat: k = 0.35 is linearly stable, yet "
         "theta1(0) = 0.1 takes it far from the coast", AGREES, "table above"],
    ])
    page.text("Every run reaches several times its start, stable or not (docs/findings.md). At theta1(0) = 0.1 "
              "the linearly stable k = 0.35 turns by more than 2 rad and drifts sideways like the unstable ones; at "
              "0.01 and 0.001 it stays on course while k = 0.2 and 0.5 still leave it. **The perturbation 0.1 is "
              "outside the linear range**: the paper's k = 0.35 picture is what a smaller one gives.")


def two_link_map(page: Page) -> dict:
    tip_lo, tip_hi, (tip,) = maps.stability_edge(0.74, 0.75, 2, xtol=1e-9)
    bluff_lo, bluff_hi, (whole,) = maps.stability_edge(1.65, 1.70, 2, k_max=2.0, xtol=1e-9)
    fluid2 = maps.fluid_threshold(2)
    panel2 = {p: maps.fluid_threshold(2, method=f"panels:{p}") for p in PANELS}
    interval = maps.stable_intervals(0.1, 2)[0]
    between = {b: maps.stable_intervals(b, 2) for b in (0.8, 0.9, 0.95, 1.2, 1.6)}
    fins = {b: maps.stable_intervals(b, 2) for b in (0.01, 0.1, 0.3, 0.5, 0.7, 0.74)}
    tongue = "every b" if all(maps.stable_intervals(b, 2) for b in np.arange(0.01, tip_lo, 0.01)) else "NOT every b"
    b_grid, k_grid = np.round(np.arange(0.01, 2.5, 0.01), 4), np.round(np.arange(0.0, 2.0 + 1e-9, 0.005), 4)
    regions = maps.stable_regions(maps.stability_map(b_grid, [k_grid], with_max_real=False))
    page.section("Two links: the stability map")
    page.claims([
        ["C75", "a stable 'shark fin' for b < 1 (§4 ¶5)", "shape only",
         f"one tongue, b from 0.01 to its tip b = {tip_lo:.7f} (k = {tip[0]:.7f}); at b = 0.1, k in "
         f"({interval[0]:.5f}, {interval[1]:.5f})", AGREES, "`maps.stable_intervals`, `maps.stability_edge`"],
        ["C74", "stable for b >= 1.68, every k (§4 ¶5)", "1.68",
         f"{bluff_lo:.7f}, every k in [{whole[0]:g}, {whole[1]:g}] at once",
         DISAGREES + " at the 3rd digit: explained below", "`maps.stability_edge`"],
        ["C73", "two stable regions in (b, k) (§4 ¶5)", "2",
         f"2: the tongue and the bluff region. The grid b 0.01:2.5:0.01, k 0:2:0.005 labels {len(regions)} "
         f"(b in {', '.join(str(r.extent['b']) for r in sorted(regions, key=lambda r: r.extent['b']))}): the "
         f"tongue's tip is thinner than the k step. Exactly: {tongue} of 0.01:{tip_lo:.2f}:0.01 has a stable "
         f"interval, and b = {', '.join(f'{b:g}' for b, iv in between.items() if not iv)} none", AGREES,
         "`maps.stable_regions`, `maps.stable_intervals`"],
        ["C79", "for a given b < 1: small k and large k unstable, an intermediate interval stable (§4 ¶5)",
         "qualitative", "one bounded interval away from 0 at every b of the tongue: " + "; ".join(
             f"b = {b:g}: ({iv[0][0]:.4f}, {iv[0][1]:.4f})" for b, iv in fins.items()), AGREES,
         "`maps.stable_intervals` (exact, k to infinity)"],
        ["C2, C5, C10, C78, C98", "for b < 1 a properly chosen k stabilises the coast (abstract, §1 ¶2, §4 ¶5, "
         "§5 (ii))", "for b < 1", f"for b < {tip_lo:.4f} only: no k >= 0 is stable for b in ({tip_lo:.4f}, 1) "
         "(exactly: b = 0.8, 0.9, 0.95 have no stable interval)", PARTLY, "`maps.stable_intervals`"],
        ["C77", "at b = 1.68 the body is 'more circular' (§4 ¶5)", "heuristic", "the threshold is where the "
         f"straight chain's mass, body and fluid, is isotropic in translation: M_uu = M_vv at b = {fluid2:.5f}",
         PARTLY + ": a sharper reason", "`maps.fluid_threshold`"],
        ["C72, I3, I4", "grid b in [0.01, 1] step 0.01, k in [0, 2] step 0.001; thresholds written >= and > "
         "(§4 ¶5, §5 (iii))", "grid", "the grid is `swimmer map --links 2 --b 0.01:1:0.01 --k 0:2:0.001`; it must "
         "extend past b = 1 to see 1.68 (ours: `swimmer figures` to b = 2.5); the edges here come without a grid, "
         "and the coast is unstable on them (>, not >=)", "informs", "`swimmer map`, `maps.stability_edge`"],
        ["C70, I8", "one eigenvalue is always 0, from invariance to translations along b1 (§4 ¶5)", "0",
         "0 at every point; the u column of A is zero, so the eigenvector is delta u, the family of coast speeds "
         "(docs/model.md 14.7): the reason differs", AGREES + " (the value)", "`linear.jacobian`; below"],
        ["C71", "the other eigenvalues depend on b and k only (§4 ¶5)", "qualitative",
         "nondimensional, with l = 1.1 fixed: A is a function of (b, k) (docs/model.md section 12)", SAME,
         "`linear.jacobian`"],
    ])
    page.text(f"**The bluff threshold is a property of the fluid and the body alone.** At b = {bluff_lo:.7f} every "
              "k turns stable at once, and that is where the straight chain's `M_uu = M_vv` (root finding on `M(0)`: "
              f"b = {fluid2:.8f}). So the threshold depends on the added mass only, and with the paper's panel "
              "method it moves:")
    page.table(["P", *map(str, PANELS), "spectral"],
               [["b where M_uu = M_vv", *(f"{panel2[p]:.4f}" for p in PANELS), f"{fluid2:.4f}"]])
    coarse = [p for p in PANELS if round(panel2[p], 2) == 1.68]
    page.text(f"P = {', '.join(map(str, coarse))} panels per link give 1.68 to the paper's digits "
              f"({', '.join(f'{panel2[p]:.4f}' for p in coarse)}). **Explained, as a hypothesis**: the paper's 1.68 is "
              f"what a coarse panel method gives; the converged value is {fluid2:.4f}.")
    (narrow,) = maps.stable_intervals(0.73, 2)
    return {"tip": tip_lo, "bluff": (bluff_lo, bluff_hi), "width_073": narrow[1] - narrow[0]}


def one_ellipse(page: Page) -> None:
    rows, worst = [], 0.0
    for b in (0.1, 0.2, 0.5, 0.9, 1.0, 1.5, 2.0):
        m1, m2 = b + b * b, b + 1.0
        inertia = b * (1 + b * b) / 4 + (1 - b * b) ** 2 / 8
        closed = m1 * (m2 - m1) / (m2 * inertia)
        st = linear.analyse(linear.jacobian(linear.coast_data(b, L, 1), []))
        ours = st.max_real ** 2 if closed > 0 else (-st.frequency ** 2 if closed < 0 else 0.0)
        fluid = np.diag(added_mass(b, L, np.zeros(0), method="bie:256"))
        worst = max(worst, float(np.abs(fluid - [b * b, 1.0, (1 - b * b) ** 2 / 8]).max()))
        rows.append([f"{b:g}", f"{closed:.12f}", f"{ours:.12f}", state_verdict(st.stable)])
    page.section("One ellipse")
    page.text("Kirchhoff's equations linearised about the coast along the major axis give `lambda^2 = m1 (m2 - m1) / "
              "(m2 I)` with `m1 = b + b^2`, `m2 = 1 + b`, `I = b (1 + b^2)/4 + (1 - b^2)^2/8` (body plus added "
              "mass, units rho pi a^2). Ours, `linear.jacobian` of one link:")
    page.table(["b", "lambda^2, closed form", "lambda^2, ours", "verdict"], rows)
    page.claims([
        ["C3, C4, C49, C96", "a rigid ellipse coasting along its major axis is unstable for every b < 1 (§1 ¶1, "
         "fig. 1, §4 ¶3, §5 ¶1)", "unstable", "lambda^2 > 0 for every b < 1 (table), a real pair: it tumbles",
         AGREES, "`linear.analyse`"],
        ["C76, I10", "stable when b >= 1 (§4 ¶5)", "b >= 1", "b > 1: an imaginary pair, stable; b = 1: lambda = 0 "
         "twice, a Jordan block (delta v grows linearly), marginal only (docs/model.md 14.12)", PARTLY,
         "`linear.analyse`"],
        ["C39", "for one ellipse the equations reduce to Kirchhoff's (§3 ¶4)", "reduction",
         f"the closed form and ours agree to 1e-14 (table); the boundary-integral added mass of one ellipse "
         f"equals (b^2, 1, (1 - b^2)^2/8) to {worst:.0e}", AGREES, "`linear.jacobian`, `added_mass(method='bie:256')`"],
    ])


def three_links(page: Page) -> None:
    slender_lo, _, (slender,) = maps.stability_edge(0.93, 0.95, 3, k_max=2.0, xtol=1e-7)
    bluff3_lo, _, (bluff3,) = maps.stability_edge(2.5, 2.6, 3, k_max=2.0, xtol=1e-7)
    fluid3 = maps.fluid_threshold(3)
    panel3 = {p: maps.fluid_threshold(3, method=f"panels:{p}") for p in (8, 16, 64)}
    area = {}
    for n_links in (2, 3):
        mids = np.arange(0.015, 1.0, 0.01)
        widths = [sum(hi - lo for lo, hi in maps.stable_intervals(b, n_links, k_max=2.0)) for b in mids]
        area[n_links] = 0.01 * float(np.sum(widths))
    b = np.round(np.arange(VOLUME_STEP, 1.0, VOLUME_STEP), 4)
    k = np.round(np.arange(0.0, 2.0 + 1e-9, VOLUME_STEP), 4)
    volume = maps.stability_map(b, [k, k], with_max_real=False)
    stable = volume["stable"].values
    labels, components = ndimage.label(stable, structure=np.ones((3, 3, 3)))
    sizes = np.bincount(labels.ravel())[1:]
    main = int(np.argmax(sizes)) + 1
    others = labels[labels > 0] != main
    other_b = b[np.argwhere((labels > 0) & (labels != main))[:, 0]] if others.any() else np.array([np.nan])
    second = int(np.sort(sizes)[-2]) if components > 1 else 0
    joined = maps.stable_regions(volume)
    table = maps.fluid_table(b, L, 3)
    wave = np.zeros_like(stable)
    for i, j1, j2 in np.argwhere(stable):
        st = linear.analyse(table.A0[i] + np.tensordot(np.array([k[j1], k[j2]]), table.Ak[i], axes=1),
                            table.accuracy[i])
        wave[i, j1, j2] = maps.mode_type(st.mode, 2) == "travelling wave"
    where = np.argwhere(wave)
    wave_b = (b[where[:, 0].min()], b[where[:, 0].max()])
    wave_k = (k[where[:, 1:].min()], k[where[:, 1:].max()])
    page.section("Three links")
    page.claims([
        ["C89", "a third stable region for b >= 3.23, k1 = k2 (§4 ¶7)", "3.23",
         f"{bluff3_lo:.5f} for k <= 2, entering at k = {bluff3[0]:.4f} (the range's top); b > 2 lies outside "
         "the range [0.01, 2] where the added mass's accuracy is measured", DISAGREES,
         "`maps.stability_edge(2.5, 2.6, 3, k_max=2)`"],
        ["C99", "bluff: b > 1.68 (two links), b > 3.23 (three) (§5 (iii))", "1.68, 3.23", "1.6637069, 2.53581",
         DISAGREES, "the two rows C74, C89"],
        ["C87, C92", "the big b < 1 region, bending (§4 ¶7, fig. 9(b))", "shape only",
         f"to its tip b = {slender_lo:.5f} (+-1e-5, see the accuracy note; k = {slender[0]:.4f}) on k1 = k2; "
         f"bending at {joined[0].census.get('bending', 0)} of {sum(joined[0].census.values())} sampled points of "
         "the volume",
         AGREES, "`maps.stability_edge(0.93, 0.95, 3, k_max=2)`, `maps.stable_regions`"],
        ["C6", "the three-link body is stable for a range of b < 1 and k1, k2 (fig. 1(c))", "qualitative",
         f"{int(stable.sum())} stable points of the volume below, b in {joined[0].extent['b']}", AGREES,
         "`maps.stability_map`"],
        ["C12, C87, C91, C93", "a second, smaller stable region with a travelling-wave mode, no two-link analogue "
         "(§1 ¶2, §4 ¶7, fig. 9(a))", "a second region",
         f"no second region: the stable set is one connected region ({components} components by face, edge and "
         f"corner contact: one of {sizes.max()} points, the others of at most {second} "
         f"at b >= {other_b.min():g}, the thin tip's grid points); the travelling "
         f"wave (theta1, theta2 in antiphase, S shape) is the dominant mode in a small part of it, b in "
         f"[{wave_b[0]:g}, {wave_b[1]:g}], k1, k2 in [{wave_k[0]:g}, {wave_k[1]:g}] ({int(wave.sum())} of "
         f"{int(stable.sum())} points)", PARTLY + ": the mode, not the region",
         f"`maps.stability_map` on b, k1, k2 step {VOLUME_STEP:g}, `maps.mode_type`"],
        ["C90", "the three-link fin (k1 = k2) is larger than the two-link one (§4 ¶7)", "larger",
         f"area in b in [0.01, 1], k in [0, 2]: {area[3]:.4f} against {area[2]:.4f} ({area[3] / area[2]:.1f} times)",
         AGREES, "`maps.stable_intervals`, midpoint rule in b, step 0.01"],
        ["C94", "the travelling wave cannot exist with two links (§4 ¶7)", "qualitative",
         "two links have one shape angle: `maps.mode_type` has no other type for them", AGREES, "`maps.mode_type`"],
        ["C86, C88, I6", "same procedure; the k1 = k2 plane (§4 ¶7); state order interleaved", "grid not stated",
         "ours: `swimmer map --links 3 --cross-section`, and `swimmer figures` (b 0.01:3.5:0.01, k 0:2:0.01, and "
         "(k1, k2) slices); the grouped order (u, v, Omega, theta1, theta2, dtheta1, dtheta2) (docs/model.md 14.10)",
         DIFFERS + " (order only)", "`swimmer map`, `swimmer figures`"],
        ["C95", "similar modes as n grows (§4 ¶7, open)", "open question", "chains to 12 links simulate; the "
         "linearisation stops at 5 links and the maps at 3", UNCHECKABLE, "README"],
    ])
    page.text(f"Unlike two links, the three-link bluff region does not open for every k at once: it enters at the "
              f"top of the k range, and the fluid-only criterion `M_uu = M_vv` lies lower, at b = {fluid3:.5f} "
              f"(panels: P = 8 {panel3[8]:.4f}, 16 {panel3[16]:.4f}, 64 {panel3[64]:.4f}). Neither the panel count "
              "nor the fluid criterion reaches 3.23. The paper does not give the k range of its three-link map; a "
              "wider range than [0, 2] can only add stable points, so it could move our threshold down, never up "
              "to 3.23. **Unexplained.**",
              "The volume was also searched to k1, k2 = 10 (step 0.1 in k, 0.04 in b, by hand on 2026-12-21): still "
              "one main region, with thin strips along k1 = 0.35 or k2 = 0.35 that split off for b near 0.7, all "
              "bending. The paper's small region may lie where neither search looked, or come from its coarser "
              "added mass; **unexplained**.",
              "**Finite perturbations** (the paper judges three links by the linear verdict alone): "
              "[`findings.md`](findings.md#finite-perturbations) has `swimmer sweep nonlinear` from theta1(0) = 0.01 "
              "on the k1 = k2 section (b 0.02 to 0.65) and on (k1, k2) slices at b = 0.1 and 0.2, 64 x 64 each, "
              "against the linear verdict on the same grids. As for two links, a band of linearly stable bodies "
              "along the stiff-spring edge leaves the coast (a third of the stable points on the section, against "
              "a fifth for two links), and bodies just beyond the soft-spring edge keep their course. Those 12,288 "
              "runs are not repeated for this page (half an hour on two cores with the surrogates to build).")


def model_and_method(page: Page) -> None:
    theta = 0.3
    paper_R = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [1, 0, -L * math.sin(theta), -L * math.sin(theta)],
                        [0, 1, L * (1 + math.cos(theta)), L * math.cos(theta)], [0, 0, 1, 1]])
    r_error = float(np.abs(velocity_map(np.array([theta]), L) - paper_R).max())
    raw = added_mass_bie(0.2, L, np.array([0.3, -0.2]), 128)
    asymmetry = float(np.abs(raw - raw.T).max() / np.abs(raw).max())
    m, J = link_inertia(0.2)
    residual = {}
    for ks in ([0.35], [0.5, 0.5]):
        swimmer = Swimmer(0.2, ks, L)
        residual[len(ks) + 1] = float(np.abs(swimmer.rhs(0.0, swimmer.state())[swimmer.layout.eta]).max())
    rng = np.random.default_rng(1)
    u_column = 0.0
    for b in rng.uniform(0.05, 2.0, 5):
        data = linear.coast_data(float(b), L, 2)
        for k in rng.uniform(0.0, 2.0, 3):
            u_column = max(u_column, float(np.abs(linear.jacobian(data, [k])[:, 0]).max()))
    traj = paper_run(0.2, 0.35)
    drift = traj.drift(body_length(2, L))
    stab = linear.analyse(linear.jacobian(linear.coast_data(0.1, L, 2), [0.35]))
    dims = {n: (StateLayout(n).eta.stop, velocity_map(np.zeros(n), L).shape) for n in (1, 2)}
    page.section("The model and the method")
    page.text("Section 14 of [`model.md`](model.md) lists the differences of definition; here each claim about the "
              "model is checked against the code where it can be.")
    page.claims([
        ["C1, C8, C41, C48", "the coast eta_e = (U, 0, .., 0) is a relative equilibrium, any U (abstract, §1 ¶2, "
         "§3 ¶5, §4 ¶2)", "f(eta_e) = 0", f"largest abs(d eta / dt) at eta_e = (1, 0, .., 0): "
         f"{residual[2]:.0e} (two links), {residual[3]:.0e} (three); d x / dt = 1", AGREES, "`Swimmer.rhs`"],
        ["C7, C14, C15", "n+1 identical ellipses, semi-axes a and b, neutrally buoyant, unbounded ideal fluid at "
         "rest; massless frictionless hinges l from the centres, linear springs k_i (§1 ¶2, §2 ¶1)", "model",
         "the same (docs/model.md sections 1, 3, 4)", SAME, "docs/model.md"],
        ["I7", "a and b called axes and semi-axes (§1 ¶2, §2 ¶1)", "wording", f"semi-axes: m = {m:g}, J = {J:g} at "
         "b = 0.2 are the semi-axis formulas", SAME, "`defaults.link_inertia`"],
        ["C9, C32", "passive: initial conditions only, no external forces (§1 ¶2, §3 ¶4, eq. (10))", "model",
         "the same; the FMUs' hinge torques default to 0 (docs/model.md sections 6, 15)", SAME, "docs/model.md"],
        ["C16, C17, C18, C23", "3(n+1) coordinates, 2n constraints, q = (x0, y0, beta0, Theta); R is 3(n+1) x "
         "(n+3), a function of beta0 and Theta (§2 ¶2-3, eq. (1))", "n+3 DOF",
         f"R has shape {dims[1][1]} (two links), {dims[2][1]} (three): n+3 columns; ours uses link 0's body-frame "
         "(u, v), so R depends on Theta only (docs/model.md 14.2)", DIFFERS + " (frame of (u, v))",
         "`mass_matrix.velocity_map`"],
        ["C19, I2", "theta_i = beta_(i+1) - beta_i (§2 ¶2)", "index", "theta_i = beta_i - beta_(i-1), as §2 ¶3 and R "
         "need (docs/model.md 14.1)", DIFFERS, "docs/model.md"],
        ["C20, C21, C22", "body frame of link 0; (u_j, v_j) in it; Omega_j = Omega_0 + sum of dtheta (§2 ¶3)",
         "model", "the same (docs/model.md section 2)", SAME, "docs/model.md"],
        ["C24, C25", "R for n = 1 (§2 ¶3, eq. (2)), general n (§2 ¶3)", "6 x 4 matrix",
         f"ours at beta0 = 0, theta1 = {theta:g} equals the printed R to {r_error:.0e}; any n", AGREES,
         "`mass_matrix.velocity_map`"],
        ["C26", "V = 1/2 Theta^T K Theta, K diagonal (§3 ¶1, eqs. (3)-(4))", "model",
         "the same (docs/model.md section 5)", SAME, "docs/model.md"],
        ["C27, C45", "M_body = diag(m, m, J); m = rho pi a b, J = rho pi a b (a^2 + b^2)/4; nondimensional m = b, "
         "J = b (1 + b^2)/4 (§3 ¶2, eqs. (5), (6) and (13))", "formulas",
         f"the same: at b = 0.2, m = {m:g}, J = {J:g}", AGREES, "`defaults.link_inertia`"],
        ["C28, C30", "M_added symmetric, a function of Theta; it carries all the fluid forces (§3 ¶3, eq. (7))",
         "model",
         f"the same; the boundary-integral matrix before symmetrising is symmetric to {asymmetry:.0e} (relative; "
         "b = 0.2, theta = (0.3, -0.2), 128 nodes)", AGREES, "`added_mass_bie`"],
        ["C29", "added mass by a panel method, count not given (§3 ¶3)", "panels",
         "spectral boundary integral to 1e-10 by default; `--added-mass panels:P` keeps a first-order panel method "
         "(docs/model.md 14.5; the panel studies above)", DIFFERS, "`swimmer.fluid.added_mass`"],
        ["C31", "T = 1/2 qdot^T M qdot, M = R^T (M_body + M_added) R (§3 ¶4, eq. (8))", "model", "the same, with "
         "body-frame velocities (docs/model.md section 5)", SAME, "docs/model.md"],
        ["C33, C34, C35", "E, p_x, p_y and h are conserved (§3 ¶4)", "conserved",
         f"relative drifts over t = 80 (b = 0.2, k = 0.35, theta1(0) = 0.1): E {drift['E']:.0e}, p {drift['p']:.0e}, "
         f"h {drift['h']:.0e}; h defined as docs/model.md 14.3 says (equal to the paper's)", AGREES,
         "`Trajectory.drift`; the harness's conservation checks"],
        ["C36, C37, C40",
         "(2n+3) first-order equations in eta = (u0, v0, Omega0, Theta, Thetadot) (§3 ¶4, eqs. (11)-(12))",
         "2n+3", f"eta has {dims[1][0]} entries (two links), {dims[2][0]} (three), in that order", AGREES,
         "`state.StateLayout.eta`"],
        ["C38", "the explicit f is omitted (§3 ¶4)", "gap", "docs/model.md section 6 states it", DIFFERS,
         "docs/model.md"],
        ["C43, C44, C46, C47", "scales a, a/U, rho pi a^2; l = 1.1 (§4 ¶2, eq. (13))", "l = 1.1",
         f"the same scales (docs/model.md section 12) and l = {L:g} everywhere here: straight length "
         f"{body_length(2, L):g} (two links), {body_length(3, L):g} (three), gap between tips {2 * L - 2:.1f}",
         SAME, "`defaults.L`"],
        ["C50, C67", "two links: eta_e has 5 entries, A is 5 x 5 with 5 eigenvalues (§4 ¶4-5, eq. (14))", "5 x 5",
         f"{stab.eigenvalues.size} eigenvalues from a {dims[1][0]} x {dims[1][0]} A", AGREES, "`linear.jacobian`"],
        ["C68, I9", "stable when no real part is positive; no tolerance given (§4 ¶5)", "criterion",
         f"abs(Re) within a Bauer-Fike tolerance (at b = 0.1, k = 0.35: {stab.tolerance:.0e}), and exact sign "
         "tests on the characteristic polynomial in the maps (docs/model.md 14.6)", DIFFERS + " (a tolerance)",
         "`linear.analyse`, `maps.stable_from_q`"],
        ["C70", "one eigenvalue always 0 (§4 ¶5)", "0", f"the u column of A is zero to {u_column:.0e} at 15 random "
         "(b, k), b in [0.05, 2]", AGREES, "`linear.jacobian`"],
        ["C102", "integrator, step, tolerances and the initial pose not stated", "gap",
         f"ours: DOP853, rtol {RTOL:g}, samples every 0.01; pose (0, 0, 0), U = 1", "informs", "`swimmer paper-runs`"],
        ["C103", "how A is computed not stated", "gap", "ours: analytic in the derivatives of M at the straight "
         "shape, which come from Chebyshev fits of the boundary-integral M (docs/model.md section 9)", "informs",
         "`linear.coast_data`"],
        ["C13, C100, C101", "flags and Foppl equilibria (cited); viscosity and vortex shedding; three dimensions "
         "(§1 ¶3, §5 (iii), (iv))", "outside the model", "outside the model of docs/model.md", UNCHECKABLE, "-"],
        ["I11", "typos (eq. (13), §4 ¶4, fig. 9)", "typos", "no number involved", UNCHECKABLE, "-"],
    ])


def own_claims(page: Page, two: dict, slender_tip: float) -> None:
    page.section("Our own claims, rechecked")
    page.table(["claim", "was", "now", "how"], [
        ["two links: nothing stable for b in [0.72, 1.66] (README, docs/findings.md)", "grid k step 0.001",
         f"the tongue reaches b = {two['tip']:.7f}; it is {two['width_073']:.1e} wide at b = 0.73",
         "`maps.stability_edge`"],
        ["two links: the bluff region from b = 1.66372", "bisection to 1e-4 over the k grid",
         f"b = {two['bluff'][0]:.7f} (bracket {two['bluff'][1] - two['bluff'][0]:.0e})", "`maps.stability_edge`"],
        ["three links k1 = k2: the slender region to b = 0.87, an isolated stable point at 0.89",
         "grid b step 0.01, k step 0.005", f"one region to its tip b = {slender_tip:.5f}: the 'isolated point' is "
         "part of its thin tip", "`maps.stability_edge`"],
    ])
    page.text("Accuracy: the brackets in b are 1e-9 (two links) and 1e-7 (three links). The two-link digits stand: "
              "they came out the same on two machines, with one BLAS thread and with several, and with fluid data "
              "resolved to 1e-8 instead of 1e-10. The three-link tip does not stand past its fifth digit. Measured "
              "by hand (`maps.stability_edge(0.90, 0.97, 3, k_max=2)`, no cache): 0.9394433 with one BLAS thread and "
              "0.9394532 with two on this machine (2026-12-21), 0.939445 and 0.939447 on another (2026-12-15); "
              "with the fluid data resolved to 1e-8, 1e-9, 1e-10 and 1e-11 (one thread): 0.9394432, 0.9394432, "
              "0.9394433, 0.9394473. At the tip two roots of the boundary polynomial of degree 8 meet, and root "
              "finding there turns the smallest change of the fluid data, rounding included, into 1e-6 to 1e-5 "
              "in b. Say **b = 0.9394 to 0.9395**. This "
              "page is computed with one BLAS thread, as the FMUs and the `swimmer` command are.")


def claim_ids(claims: str) -> list[str]:
    """Every id of the claims table in ``claims`` (the text of docs/paper_claims.md), in its order."""
    return re.findall(r"^\| ([CI]\d+) \|", claims, flags=re.MULTILINE)


def index(page: Page, claims: str) -> None:
    ids = claim_ids(claims)
    missing = [cid for cid in ids if cid not in page.verdicts]
    if missing:
        raise ValueError(f"no verdict for {', '.join(missing)}: every claim of docs/paper_claims.md needs one")
    counts: dict[str, int] = {}
    rows = []
    for cid in ids:
        given = page.verdicts[cid]
        for v, _ in given:
            word = next(w for w in VERDICTS if v.strip("*").startswith(w))
            counts[word] = counts.get(word, 0) + 1
        rows.append([cid, "; ".join(f"{v} ({section})" for v, section in given)])
    page.section("Every claim")
    page.text(f"The {len(ids)} ids of [`paper_claims.md`](paper_claims.md), each with its verdicts above (a claim "
              "checked in two places has two). Verdicts given: " + ", ".join(f"{word} {n}" for word, n in
                                                                            sorted(counts.items())) + ".")
    page.table(["id", "verdict (section)"], rows)


def reproduction_page(claims: str) -> list[str]:
    """The page's Markdown lines, every claim of ``claims`` (docs/paper_claims.md's text) with its verdict.

    Raises ``ValueError`` if a claim of ``claims`` gets no verdict.
    """
    page = Page()
    page.lines += ["# Reproducing Jing & Kanso (2012)", ""]
    page.text("Generated by `python -m swimmer.studies.pages --only reproduction` (`swimmer.studies.reproduction`): "
              "every number of \"ours\" is computed by it, in one run, from the functions it names. The paper: "
              f"{PAPER}. Places in it are given by section, paragraph, equation and figure number, as "
              "[`paper_claims.md`](paper_claims.md) explains (section 4, paragraph 6 is `§4 ¶6`); its claims are "
              "numbered as there, and the last section lists every one with its verdict. The model is "
              "[`model.md`](model.md): it is not adjusted to the paper; section 14 there lists the differences "
              "of definition.",
              "Verdicts: **agrees** (to the digits the paper prints), **disagrees** (with the evidence, or said to "
              "be unexplained), **partly** (one part holds, one does not: the row says which), **same model** "
              "(a definition the code shares), **differs by definition** (docs/model.md section 14), **informs** "
              "(no number to compare), **not checkable here** (outside the model). All runs: l = 1.1 (the "
              "paper's), spectral added mass to 1e-10 unless a panel count is named.")
    linear_example(page)
    nonlinear_runs(page)
    two = two_link_map(page)
    one_ellipse(page)
    three_links(page)
    model_and_method(page)
    slender_tip = maps.stability_edge(0.93, 0.95, 3, k_max=2.0, xtol=1e-7)[0]
    own_claims(page, two, slender_tip)
    index(page, claims)
    return page.lines
