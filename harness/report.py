"""Reports of a validation: the summary table (text), JSON, and HTML with figures."""

from __future__ import annotations

import html
import json
import re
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
    times = ", ".join(f"{k} {v:.1f} s" for k, v in report.timings.items())
    lines.append(f"  {report.fmu.model_name}: {report.verdict()}; {times}")
    return "\n".join(lines)


#: version of the JSON report's layout (``write_json``); 1 was ``{model name: entry}``
JSON_LAYOUT = 2


def entry(report: Report, page: Path | None = None) -> dict:
    """The JSON entry of a validated FMU (``Report.as_dict``, ``error`` null, the HTML page)."""
    return {**report.as_dict(), "error": None, "html": None if page is None else str(page)}


def unfinished_entry(path: Path, model: str | None, why: str, error: str | None = None) -> dict:
    """The JSON entry of an FMU without a report: unusable (``error``), interrupted or not started
    (``why``); never passed."""
    return {"fmu": str(path), "model": model, "complete": False, "passed": False, "verdict": why,
            "error": error, "html": None, "checks": []}


def document(entries: list[dict], exit_status: int, interrupted: str | None = None) -> dict:
    """The JSON report (layout ``JSON_LAYOUT``): ``passed`` (every FMU validated completely and
    passed), ``complete`` (not interrupted, every FMU has a report), ``interrupted`` (``null`` or
    the signal's name), ``exit_status``, and ``fmus``: one entry per FMU, in the command line's
    order, each with its ``fmu`` path (the key: a model name may repeat), ``model``, ``complete``,
    ``passed``, ``verdict``, ``error`` and its checks."""
    complete = interrupted is None and all(e["complete"] for e in entries)
    return {"layout": JSON_LAYOUT, "passed": bool(entries) and complete and all(e["passed"] for e in entries),
            "complete": complete, "interrupted": interrupted, "exit_status": exit_status, "fmus": entries}


def write_json(entries: list[dict | Report], path: Path, exit_status: int | None = None,
               interrupted: str | None = None) -> None:
    """Write ``document(entries, ..)`` to ``path`` (whole or not at all: through a temporary file);
    a ``Report`` among ``entries`` stands for its ``entry``. ``exit_status`` defaults to 0 or 1."""
    entries = [entry(e) if isinstance(e, Report) else e for e in entries]
    if exit_status is None:
        exit_status = 0 if all(e["passed"] for e in entries) else 1
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(path.name + ".part")
    part.write_text(json.dumps(document(entries, exit_status, interrupted), indent=1))
    part.replace(path)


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

    lin = report.linear_reference
    if lin is not None and lin.directions:
        fig = Figure(figsize=(6.5, 4))
        ax = fig.add_subplot()
        for mode, direction in enumerate(lin.directions):
            for eps, style in zip(EPSILONS, ("-", "--"), strict=True):
                run = report.outcomes[f"{report.linear_prefix}/mode{mode + 1}/{eps:g}"]
                if run.ok:
                    err = linear_error(run, fmu, lin, direction, eps)
                    ax.semilogy(run["time"][1:], err[1:] / eps**2, style, lw=0.8,
                                label=f"mode {mode + 1}, eps={eps:g}")
        at = report.linear_at or {}
        where = "" if at.get("requested", True) else f" at b={at['b']:g}" + (f", k={at['k']}" if at["k"] else "")
        ax.set(xlabel="t / (a/U)", ylabel="|nonlinear - linear| / eps^2",
               title=f"Error against expm(A t){where}, scaled by eps^2")
        ax.legend(fontsize=7)
        out.append(("Deviation from expm(A t): scaled by eps^2 the two amplitudes' curves coincide",
                    _save(fig, folder / "linear_error.png")))
    return out


def write_html(report: Report, folder: Path) -> Path:
    """``folder/index.html``: the table of checks and the figures."""
    pictures = figures(report, folder)
    rows = "\n".join(
        f"<tr class='{'skip' if c.passed is None else c.status.lower()}'><td>{c.status}</td>"
        f"<td>{html.escape(c.name)}</td>"
        f"<td>{_figure_text(c.figure)}</td><td>{html.escape(c.threshold)}</td><td>{html.escape(c.note)}</td></tr>"
        for c in report.checks)
    images = "\n".join(f"<figure><img src='{name}' alt='{html.escape(caption)}'><figcaption>{html.escape(caption)}"
                       "</figcaption></figure>" for caption, name in pictures)
    times = "".join(f"<li>{html.escape(k)}: {v:.1f} s</li>" for k, v in report.timings.items())
    verdict = "PASS" if report.passed else "FAIL"
    linear_note = f"<p><strong>{html.escape(report.linear_note)}</strong></p>" if report.linear_note else ""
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
{linear_note}
<table><tr><th>status</th><th>check</th><th>figure</th><th>threshold</th><th>note</th></tr>
{rows}</table>
<h2>Time</h2><ul>{times}</ul>
<h2>Figures</h2>
{images}
</body></html>"""
    path = folder / "index.html"
    path.write_text(page)
    return path


def unique_folders(names: list[str | None]) -> list[str]:
    """A folder name per FMU, in order: its model name (characters other than letters, digits,
    ``._-`` made ``_``; ``fmu`` for none), with ``-2``, ``-3``, .. for a repeated one, skipping
    names that another FMU's model has."""
    names = [re.sub(r"[^A-Za-z0-9._-]", "_", name or "fmu").lstrip(".") or "fmu" for name in names]
    models, used, out = set(names), set(), []
    for name in names:
        folder, i = name, 1
        while folder in used or (folder != name and folder in models):
            i += 1
            folder = f"{name}-{i}"
        used.add(folder)
        out.append(folder)
    return out
