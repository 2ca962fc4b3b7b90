"""Figures of the validation cases: error against h or dt on log axes, tether stability.
Axes in physical units."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ibframe.plots import pyplot


def _loglog_chart(series, path, xkey, xscale, xlabel, ylabel, title, reference_order) -> Path:
    """Error against a resolution parameter on log axes, with a dashed reference slope drawn
    through the first series. series : dicts with 'label', xkey (list) and 'errors' (list)."""
    plt = pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(5.5, 4.0), dpi=120)
    for s in series:
        x = np.asarray(s[xkey]) * xscale
        ax.loglog(x, np.maximum(np.asarray(s["errors"], dtype=float), 1e-17), "o-",
                  label=s["label"])
    if series:
        x = np.asarray(series[0][xkey]) * xscale
        e0 = max(float(series[0]["errors"][0]), 1e-17)
        ax.loglog(x, e0 * (x / x[0]) ** reference_order, "k--", lw=0.8,
                  label=f"slope {reference_order:g}")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(frameon=False, fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_convergence(series, path, title="", reference_order=2.0) -> Path:
    """Error against grid spacing on log axes.

    series : list of dicts with keys 'label', 'h' (list, m), 'errors' (list).
    """
    return _loglog_chart(series, path, "h", 1e6, "h [µm]", "relative L2 velocity error", title,
                         reference_order)


def plot_temporal_convergence(dts, errors, path, title="", reference_order=2.0) -> Path:
    """Error against time step [s] on log axes, with a reference slope."""
    return _loglog_chart([{"label": "ibframe", "dt": dts, "errors": errors}], path, "dt", 1.0,
                         "dt [s]", "relative L2 velocity error (vs. time-exact)", title,
                         reference_order)


def plot_tether_stability(result: dict, path) -> Path:
    """Two panels: largest stable dt against tether stiffness (with the fitted law), and the
    slip (profile error, wall displacement) against stiffness."""
    plt = pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.0), dpi=120)
    rows = result["stability"]
    for n in sorted({r["n"] for r in rows}):
        rr = [r for r in rows if r["n"] == n]
        k = np.array([r["stiffness_N_m3"] for r in rr])
        a.loglog(k, [r["dt_max_s"] for r in rr], "o-", label=f"measured, {n} rows")
        c = np.mean([r["coefficient"] for r in rr])
        # the fitted law c sqrt(rho h / kappa), with each row's sqrt(rho h / kappa) taken as
        # dt_max / coefficient
        scale = np.array([r["dt_max_s"] / r["coefficient"] for r in rr])
        a.loglog(k, c * scale, "k--", lw=0.8,
                 label=f"{c:.2f} sqrt(rho h / kappa)")
    a.set_xlabel("tether stiffness kappa [N/m^3]")
    a.set_ylabel("largest stable dt [s]")
    a.grid(alpha=0.3, which="both")
    a.legend(frameon=False, fontsize=8)
    a.set_title("explicit IB: stability limit of tethered walls", fontsize=9)
    s = result["slip"]
    k = [r["stiffness_N_m3"] for r in s]
    b.loglog(k, [r["profile_error"] for r in s], "o-", label="profile error (rel. L2)")
    b.loglog(k, [r["max_displacement_m"] / (result["parameters"]["width_m"]) for r in s], "s-",
             label="wall displacement / W")
    b.set_xlabel("tether stiffness kappa [N/m^3]")
    b.grid(alpha=0.3, which="both")
    b.legend(frameon=False, fontsize=8)
    b.set_title(f"steady Poiseuille at dt = {result['slip_dt_s']:.3g} s", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
