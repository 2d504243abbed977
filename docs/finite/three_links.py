"""Three links: the finite-perturbation verdicts of ``swimmer sweep nonlinear`` against the linear ones.

    .venv/bin/swimmer sweep nonlinear --links 3 --b 0.1:0.1:0.1 --k 0.05:0.68:0.01 --k2 0.05:0.68:0.01 \\
        --eps 0.01 --store b0.1.zarr
    .venv/bin/python docs/finite/three_links.py b0.1.zarr [b0.2.zarr ..] --out docs/finite/three_links.png

For each complete store (a ``(k1, k2)`` slice at one ``b``, or the ``k1 = k2`` section over
``(b, k)``) it prints the runs by how they ended, the linearly stable runs that left the coast, the
linearly unstable ones that kept it, and how many verdicts a departure threshold anywhere in
``[pi/4, pi/2]`` would change; and draws one panel per store: the runs that left the coast, with the
linear verdict's stable set outlined.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy, as every entry point (docs/fmi_notes.md)

import matplotlib  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

from swimmer.stability import finite_perturbation as finite  # noqa: E402
from swimmer.stability import maps  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def verdicts(ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[str, str]]:
    """``(status, max_beta, linearly stable)`` of a store's single ``eps``, as 2-D arrays over its two swept
    axes, and the names of those axes."""
    status, max_beta = ds["status"].isel(eps=0), ds["max_beta"].isel(eps=0)
    if "k1" in ds.coords:
        if ds.sizes["b"] != 1:
            raise ValueError("a (k1, k2) store must hold one b")
        linear = maps.stability_map(ds["b"].values, [ds["k1"].values, ds["k2"].values], float(ds.attrs["l"]),
                                    with_max_real=False)
        axes = ("k1", "k2")
        return (status.isel(b=0).values, max_beta.isel(b=0).values, linear["stable"].isel(b=0).values, axes)
    linear = maps.stability_map(ds["b"].values, [ds["k"].values], float(ds.attrs["l"]), with_max_real=False,
                                cross_section=True)
    return status.values, max_beta.values, linear["stable"].values, ("b", "k")


def summary(name: str, status: np.ndarray, max_beta: np.ndarray, stable: np.ndarray) -> list[str]:
    """The lines printed for one store."""
    left = finite.departed(status)
    counts = ", ".join(f"{int((status == code).sum())} {word}" for code, word in enumerate(finite.STATUS))
    kept_unstable = ~left & ~stable
    near = (status == 0) & (max_beta > math.pi / 4)  # would depart at a threshold of pi/4
    return [f"{name}: {status.size} runs: {counts}",
            f"  linearly stable: {int(stable.sum())}, of which left the coast: {int((stable & left).sum())}",
            f"  linearly unstable: {int((~stable).sum())}, of which kept their course: {int(kept_unstable.sum())}",
            f"  a departure threshold in [pi/4, pi/2] changes {int(near.sum())} verdicts; "
            f"largest turn of a run that stayed: {float(max_beta[status == 0].max(initial=0.0)):.3g} rad"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("stores", nargs="+", metavar="STORE")
    parser.add_argument("--out", required=True, metavar="PNG")
    args = parser.parse_args(argv)
    fig, panels = plt.subplots(1, len(args.stores), figsize=(4.6 * len(args.stores), 4.2), squeeze=False)
    for store, ax in zip(args.stores, panels[0], strict=True):
        ds = xr.open_zarr(store).load()
        if not bool(ds["chunk_done"].all()):
            raise SystemExit(f"{store}: incomplete: resume the sweep first")
        status, max_beta, stable, (xname, yname) = verdicts(ds)
        label = f"b = {float(ds['b'][0]):g}" if xname == "k1" else "k1 = k2"
        for line in summary(f"{store} ({label})", status, max_beta, stable):
            print(line)
        print(f"  energy drift at most {float(np.nanmax(ds['energy_drift'].values)):.2g}")
        x, y = ds[xname].values, ds[yname].values
        extent = (y[0], y[-1], x[0], x[-1])
        ax.imshow(finite.departed(status), origin="lower", extent=extent, aspect="auto", cmap="Greys",
                  vmin=0, vmax=1.6, interpolation="nearest")
        ax.contour(y, x, stable.astype(float), levels=[0.5], colors="tab:red", linewidths=1.2)
        disagree = finite.departed(status) == stable
        yy, xx = np.meshgrid(y, x)
        ax.plot(yy[disagree & stable], xx[disagree & stable], "o", ms=1.6, color="tab:orange",
                label="linearly stable, left the coast")
        ax.plot(yy[disagree & ~stable], xx[disagree & ~stable], "o", ms=1.6, color="tab:blue",
                label="linearly unstable, kept its course")
        ax.set_xlabel(yname)
        ax.set_ylabel(xname)
        ax.set_title(f"three links, {label}, eps = {float(ds['eps'][0]):g}")
    panels[0][0].legend(loc="upper right", fontsize=7)
    fig.suptitle("grey: left the coast (turned past pi/2, bent, touched)\nred outline: the linearly stable set",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
