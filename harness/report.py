"""Reports of a validation: the summary table (text), JSON, and HTML with figures."""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from swimmer import plots
from swimmer.simulate import Trajectory

from .checks import linear_error
from .scenarios import EPSILONS
from .validate import Report


def _figure_text(value: float | None) -> str:
    return "-" if value is None else f"{value:.3g}"


def table(report: Report) -> str:
    """The summary table: one line per check, then the verdict and where the time went."""
    lines = [f"{report.fmu.model_name} ({report.fmu.path}): {report.fmu.n_links} link(s), b={report.b:g}, "
             f"k={report.k}, l={report.fmu.l:g}; reference: {report.reference}"]
    width = max(len(c.name) for c in report.checks)
    lines.append(f"  {'status':6}  {'check':{width}}  {'figure':>10}  threshold")
    for c in report.checks:
        lines.append(f"  {c.status:6}  {c.name:{width}}  {_figure_text(c.figure):>10}  {c.threshold}")
        if c.passed is False or c.passed is None:
            lines.append(f"  {'':6}  {'':{width}}  {c.note}")
    failed = sum(c.passed is False for c in report.checks)
    verdict = "PASS" if report.passed else f"FAIL ({failed} of {len(report.checks)} checks)"
    times = ", ".join(f"{k} {v:.1f} s" for k, v in report.timings.items())
    lines += [f"  note: {note}" for note in report.notes]
    lines.append(f"  {report.fmu.model_name}: {verdict}; {times}")
    return "\n".join(lines)


def write_json(reports: list[Report], path: Path) -> None:
    """One entry per FMU, each with one entry per check (figure, threshold, pass/fail, note)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({r.fmu.model_name: r.as_dict() for r in reports}, indent=1))


def _save(fig: Figure, path: Path) -> str:
    FigureCanvasAgg(fig).print_png(path)
    return path.name


def figures(report: Report, folder: Path) -> list[tuple[str, str]]:
    """The PNGs of one report, as ``(caption, file name)``."""
    folder.mkdir(parents=True, exist_ok=True)
    base, fmu, out = report.outcomes["base"], report.fmu, []
    if base.ok:
        t = base["time"]
        fig = Figure(figsize=(6.5, 4.5))
        ax = fig.add_subplot()
        links = [j for j in range(fmu.n_links) if f"link{j}_x" in base.result["values"]]
        for j in links:
            ax.plot(base[f"link{j}_x"], base[f"link{j}_y"], lw=0.8, label=f"link {j} centre")
        if not links:
            ax.plot(base["x"], base["y"], lw=0.8, label="link 0 centre")
        for i in np.linspace(0, len(t) - 1, 9).astype(int)[1:]:
            if links:
                ax.plot([base[f"link{j}_x"][i] for j in links], [base[f"link{j}_y"][i] for j in links], "k.-", lw=1)
        ax.set(xlabel="x / a", ylabel="y / a", title=f"{fmu.model_name}: base run, the chain every {t[-1] / 8:g}")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=7)
        out.append(("Trajectory of the link centres, with the chain drawn at eight times",
                    _save(fig, folder / "trajectory.png")))

        # the core's figures of a run, drawn from the FMU's outputs
        run = Trajectory.from_columns({"time": t, **base.result["values"]}, fmu.n)
        title = f"{fmu.model_name}: base run"
        out.append(("Orientation and shape angles", plots.plot_angles(run, folder / "angles.png", title).name))
        out.append(("Energy exchange between the body, the fluid and the springs, and the relative error of E",
                    plots.plot_energy(run, folder / "energy.png", title).name))

    lin = report.linearisation
    if lin.directions:
        fig = Figure(figsize=(6.5, 4))
        ax = fig.add_subplot()
        for mode, direction in enumerate(lin.directions):
            for eps, style in zip(EPSILONS, ("-", "--"), strict=True):
                run = report.outcomes[f"linear/mode{mode + 1}/{eps:g}"]
                if run.ok:
                    err = linear_error(run, fmu, lin, direction, eps)
                    ax.semilogy(run["time"][1:], err[1:] / eps**2, style, lw=0.8,
                                label=f"mode {mode + 1}, eps={eps:g}")
        ax.set(xlabel="t / (a/U)", ylabel="|nonlinear - linear| / eps^2",
               title="Error against expm(A t), scaled by eps^2")
        ax.legend(fontsize=7)
        out.append(("Deviation from expm(A t): scaled by eps^2 the two amplitudes' curves coincide",
                    _save(fig, folder / "linear_error.png")))
    return out


def write_html(report: Report, folder: Path) -> Path:
    """``folder/index.html``: the table of checks and the figures."""
    pictures = figures(report, folder)
    rows = "\n".join(
        f"<tr class='{c.status.lower()}'><td>{c.status}</td><td>{html.escape(c.name)}</td>"
        f"<td>{_figure_text(c.figure)}</td><td>{html.escape(c.threshold)}</td><td>{html.escape(c.note)}</td></tr>"
        for c in report.checks)
    images = "\n".join(f"<figure><img src='{name}' alt='{html.escape(caption)}'><figcaption>{html.escape(caption)}"
                       "</figcaption></figure>" for caption, name in pictures)
    times = "".join(f"<li>{html.escape(k)}: {v:.1f} s</li>" for k, v in report.timings.items())
    verdict = "PASS" if report.passed else "FAIL"
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{report.fmu.model_name}: {verdict}</title>
<style>body{{font-family:sans-serif;max-width:70em;margin:2em auto}} table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:2px 6px;vertical-align:top}} tr.fail td{{background:#fdd}}
tr.skip td{{color:#777}} img{{max-width:100%}}</style></head><body>
<h1>{html.escape(report.fmu.model_name)}: {verdict}</h1>
<p>{html.escape(str(report.fmu.path))}: {report.fmu.n_links} link(s), b = {report.b:g}, k = {report.k},
l = {report.fmu.l:g}. Reference model: {html.escape(report.reference)}.
Linearisation at the coast: {"stable" if report.linearisation.stable else "unstable"},
frequencies {", ".join(f"{f:.5g}" for f in report.linearisation.frequencies) or "-"}.</p>
<table><tr><th>status</th><th>check</th><th>figure</th><th>threshold</th><th>note</th></tr>
{rows}</table>
{"".join(f"<p>Note: {html.escape(n)}</p>" for n in report.notes)}
<h2>Time</h2><ul>{times}</ul>
<h2>Figures</h2>
{images}
</body></html>"""
    path = folder / "index.html"
    path.write_text(page)
    return path
