"""Figures of the validation cases: error against h or dt on log axes, tether stability, the
stiff membrane's stable dt against stiffness.
Axes in physical units."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ibframe.plots import pyplot


def _finish(plt, fig, ax, path) -> Path:
    """Grid, legend, tight layout; save to ``path``, close, return it."""
    ax.grid(alpha=0.3, which="both")
    ax.legend(frameon=False, fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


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
    return _finish(plt, fig, ax, path)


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


def plot_stiff_membrane(result: dict, path) -> Path:
    """The largest stable dt [s] against the red cell's area modulus K [dyn/cm], one curve per IB
    scheme (``ibframe validate stiff-membrane``): a row whose search never failed (bracket
    [dt, None]) is a lower bound, drawn as a triangle up; the bracket's top, where there is
    one, as a tick. Beside them Crowl & Fogelson's dt and a K^-1/2 slope (the explicit law
    c sqrt(rho h^3 / E), E = 2 (G + 2 K)) through the explicit scheme's first point."""
    plt = pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.0, 4.4), dpi=120)
    rows = result["results"]
    for scheme in dict.fromkeys(r["scheme"] for r in rows):
        rr = sorted((r for r in rows if r["scheme"] == scheme),
                    key=lambda r: r.get("K_dyn_cm", 500.0))
        K = np.array([r.get("K_dyn_cm", 500.0) for r in rr])
        dt = np.array([r["dt_max_s"] for r in rr])
        line, = ax.loglog(K, dt, "o-", label=f"{scheme}")
        for k, r in zip(K, rr):
            top = r["bracket"][1]
            if top is None:
                ax.plot([k], [r["dt_max_s"]], "^", color=line.get_color(), ms=11)
            else:
                ax.plot([k], [top], "_", color=line.get_color(), ms=10)
        if scheme == "explicit" and len(rr) > 1:
            E = np.array([r["E_N_m"] for r in rr])
            ax.loglog(K, dt[0] * np.sqrt(E[0] / E), "k--", lw=0.8,
                      label="c sqrt(rho h^3 / E)")
    ax.axhline(result["seed_dt_s"], color="0.4", ls=":", lw=1,
               label=f"Crowl & Fogelson's dt {result['seed_dt_s']:.0e} s")
    ax.set_xlabel("red-cell area modulus K [dyn/cm]")
    ax.set_ylabel("largest stable dt [s] (triangle: at least, every trial stable)")
    ax.set_title(f"{result['solver']}: stiff red cell at h = {result['h_m'] * 1e6:.3g} um in "
                 f"shear, {result['steps_per_trial']}-step trials", fontsize=9)
    return _finish(plt, fig, ax, path)


def plot_stability_map(result: dict, path) -> Path:
    """The largest stable dt [s] of every search of ``ibframe validate stiff-membrane`` against
    the cell's stiffness E + E_B pi^2 / ds^2 [N/m] (E the linearised tension stiffness the
    estimate uses, the second term the bending stiffness it leaves out; ds the marker spacing):
    one colour per IB scheme, one marker per modulus varied (area K, shear G, bending E_B,
    platelet S); lower bounds (every trial stable) as triangles up. Beside them the explicit law
    dt = c sqrt(rho h^3 / E) with c the median over the explicit rows whose bending term is
    below a tenth of E, and Crowl & Fogelson's operating point (Table I, dt = 2e-8 s) as a
    star."""
    plt = pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.4, 4.6), dpi=120)
    rows = result["results"]
    marks = {"area": "o", "shear": "s", "bending": "D", "platelet": "P"}
    colours = {}
    for r in rows:
        col = colours.setdefault(r["scheme"], f"C{len(colours)}")
        m = r.get("modulus", "area")
        x = r["E_N_m"] + r.get("bending_N_m", 0.0)
        lower = r["bracket"][1] is None
        ax.loglog([x], [r["dt_max_s"]], "^" if lower else marks[m], color=col,
                  ms=10 if lower else 6, mfc="none" if lower else col)
    for scheme, col in colours.items():
        ax.plot([], [], "o", color=col, label=scheme)
    for m, mk in marks.items():
        if any(r.get("modulus", "area") == m for r in rows):
            ax.plot([], [], mk, color="0.3", mfc="none", label={
                "area": "varying K", "shear": "varying G", "bending": "varying E_B",
                "platelet": "platelet S"}[m])
    fit = [r["c_inertial"] for r in rows if r["scheme"] == "explicit"
           and r["bracket"][1] is not None and r.get("bending_N_m", 0.0) < 0.1 * r["E_N_m"]]
    if fit:
        c = float(np.median(fit))
        xs = np.array(sorted(r["E_N_m"] + r.get("bending_N_m", 0.0) for r in rows))
        scale = rows[0]["sqrt_rho_h3_over_E_s"] * math.sqrt(rows[0]["E_N_m"])   # sqrt(rho h^3)
        ax.loglog(xs, c * scale / np.sqrt(xs), "k--", lw=0.8,
                  label=f"explicit law {c:.3g} sqrt(rho h^3 / E)")
    seed = [r for r in rows if r.get("modulus", "area") == "area" and
            abs(r.get("value", r.get("K_dyn_cm", 0)) - 500.0) < 1e-9]
    if seed:
        ax.plot([seed[0]["E_N_m"] + seed[0].get("bending_N_m", 0.0)], [result["seed_dt_s"]], "*",
                color="k", ms=14, label="Crowl & Fogelson's operating point")
    ax.set_xlabel("stiffness E + E_B pi^2 / ds^2 [N/m]")
    ax.set_ylabel("largest stable dt [s] (triangle: at least)")
    ax.set_title(f"{result['solver']}: stability map at h = {result['h_m'] * 1e6:.3g} um, "
                 f"{result['steps_per_trial']}-step trials", fontsize=9)
    return _finish(plt, fig, ax, path)


def plot_stability_limits(result: dict, path) -> Path:
    """The stiff-membrane searches that vary the fluid or the walls rather than the cell: the
    largest stable dt [s] against the viscosity [cP] (on the LBM against tau = 1/2 + 3 nu dt /
    h^2 at the limit, the bottom axis, with the viscosity written beside each point), with the
    inertial law's flat line and a viscous law's slope through the 1.2 cP point; and against the
    FFT solver's wall tether stiffness kappa [N/m^3] with the measured law C sqrt(rho h / kappa)
    (``solvers.fftns.solver.TETHER_DT_COEFF``). One colour per IB scheme; lower bounds as
    triangles up."""
    plt = pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = result["results"]
    visc = [r for r in rows if r.get("modulus") == "viscosity"]
    if visc:    # the Table I search at the case's own viscosity is the sweep's reference point
        visc += [r for r in rows if r.get("modulus", "area") == "area" and r.get("value") == 500.0
                 and "viscosity_Pa_s" in r]
    teth = [r for r in rows if r.get("modulus") == "tether"]
    panels = [p for p in (("viscosity", visc), ("tether", teth)) if p[1]]
    fig, axes = plt.subplots(1, len(panels), figsize=(5.6 * len(panels), 4.4), dpi=120,
                             squeeze=False)
    lbm = result["solver"] == "lbm"
    colours = {}
    for ax, (kind, rr) in zip(axes[0], panels):
        for r in rr:
            col = colours.setdefault(r["scheme"], f"C{len(colours)}")
            x = ((r["tau_at_limit"] if lbm else r["viscosity_Pa_s"] * 1e3)
                 if kind == "viscosity" else r["value"])
            lower = r["bracket"][1] is None
            ax.loglog([x], [r["dt_max_s"]], "^" if lower else "o", color=col,
                      mfc="none" if lower else col, ms=9 if lower else 6)
            if kind == "viscosity" and lbm:
                ax.annotate(f"{r['viscosity_Pa_s'] * 1e3:g} cP", (x, r["dt_max_s"]), fontsize=6,
                            xytext=(3, 3), textcoords="offset points")
        for scheme, col in colours.items():
            ax.plot([], [], "o", color=col, label=scheme)
        if kind == "viscosity":
            ref = [r for r in rr if r["scheme"] == rr[0]["scheme"]]
            base = min(ref, key=lambda r: abs(r["viscosity_Pa_s"] - 1.2e-3))
            xs = np.array(sorted((r["tau_at_limit"] if lbm else r["viscosity_Pa_s"] * 1e3)
                                 for r in ref))
            x0 = base["tau_at_limit"] if lbm else base["viscosity_Pa_s"] * 1e3
            ax.plot(xs, np.full_like(xs, base["dt_max_s"]), "k--", lw=0.8,
                    label="inertial law (no viscosity)")
            if not lbm:
                ax.plot(xs, base["dt_max_s"] * xs / x0, "k:", lw=0.8, label="viscous law ~ mu")
            ax.set_xlabel("tau at the limit (1/2 + 3 nu dt / h^2)" if lbm else "viscosity [cP]")
            ax.set_title(f"{result['solver']}: Table I red cell, viscosity varied", fontsize=9)
        else:
            from solvers.fftns.solver import TETHER_DT_COEFF
            ks = np.array(sorted(r["value"] for r in rr))
            if rr[0].get("c_tether"):      # sqrt(rho h) = (dt / c) sqrt(kappa)
                scale = rr[0]["dt_max_s"] / rr[0]["c_tether"] * np.sqrt(rr[0]["value"])
                ax.loglog(ks, TETHER_DT_COEFF * scale / np.sqrt(ks), "k--", lw=0.8,
                          label=f"{TETHER_DT_COEFF} sqrt(rho h / kappa)")
            ax.set_xlabel("wall tether stiffness kappa [N/m^3]")
            ax.set_title(f"{result['solver']}: Table II platelet, tethered walls varied",
                         fontsize=9)
        ax.axhline(result["seed_dt_s"], color="0.5", lw=0.6, ls="-.",
                   label="Crowl & Fogelson's dt 2e-8 s")
        ax.set_ylabel("largest stable dt [s] (triangle: at least)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(frameon=False, fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_cell_shear(result: dict, path) -> list:
    """A single cell in shear (the case rbc-shear, like Crowl & Fogelson 2010, Fig. 5): the
    outline at the end, the tracked marker's path over the last averaged period and the
    disturbance velocity (the flow minus the imposed shear) as arrows, all in um (PNG at
    ``path``); and beside it (``*_series.png``) the inclination, the axis ratio and the tracked
    marker's phase against time in ms."""
    plt = pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    out = []
    fig, ax = plt.subplots(figsize=(5.5, 5.0), dpi=120)
    f = result["field"]
    x, y = np.asarray(f["x"]) * 1e6, np.asarray(f["y"]) * 1e6
    du, dv = np.asarray(f["du"]) * 1e3, np.asarray(f["dv"]) * 1e3
    cx, cy = np.mean(result["outline_m"][0]) * 1e6, np.mean(result["outline_m"][1]) * 1e6
    half = 1.1 * 8.0
    sel_x = np.abs(x - cx) < 2 * half
    sel_y = np.abs(y - cy) < 2 * half
    q = ax.quiver(x[sel_x][None, :], y[sel_y][:, None], du[np.ix_(sel_y, sel_x)],
                  dv[np.ix_(sel_y, sel_x)], color="0.55", width=0.003)
    ax.quiverkey(q, 0.8, 1.02, float(np.nanmax(np.hypot(du, dv))) / 2 or 1.0,
                 f"{float(np.nanmax(np.hypot(du, dv))) / 2:.2g} mm/s", labelpos="E",
                 fontproperties={"size": 7})
    ox, oy = np.asarray(result["outline_m"][0]) * 1e6, np.asarray(result["outline_m"][1]) * 1e6
    ax.fill(ox, oy, color="tab:red", alpha=0.25, lw=0)
    ax.plot(np.append(ox, ox[0]), np.append(oy, oy[0]), color="tab:red", lw=1.5)
    px, py = (np.asarray(v) * 1e6 for v in result["marker_path_m"])
    ax.plot(px, py, color="k", lw=0.8, ls=":", label="tracked marker")
    ax.plot(px[-1:], py[-1:], "ko", ms=3)
    ax.set_xlim(cx - 1.6 * half, cx + 1.6 * half)
    ax.set_ylim(cy - 1.6 * half, cy + 1.6 * half)
    ax.set_aspect("equal")
    ax.set_xlabel("x [µm]")
    ax.set_ylabel("y [µm]")
    inc = result.get("inclination_deg")
    title = (f"{result['solver']}: {result['regime']}"
             + (f", {inc:.1f}°, {result['axis_ratio']:.2f} : 1" if inc is not None else "")
             + f"\nh = {result['h_m'] * 1e6:.3g} µm, {result['shear_rate_1_s']:g} 1/s, "
               f"t = {result['t_end_s'] * 1e3:.3g} ms; arrows: flow minus imposed shear")
    ax.set_title(title, fontsize=8)
    ax.legend(frameon=False, fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    out.append(path)

    s = result["series"]
    t = np.asarray(s["t"]) * 1e3
    theta = np.unwrap(2 * np.asarray(s["inclination"])) / 2
    psi = np.unwrap(np.asarray(s["marker_angle"])) - theta
    fig, axs = plt.subplots(3, 1, figsize=(6.0, 6.5), dpi=120, sharex=True)
    axs[0].plot(t, np.degrees(theta), lw=1)
    axs[0].set_ylabel("inclination [°]")
    axs[1].plot(t, s["axis_ratio"], lw=1, label="extents")
    axs[1].plot(t, s["axis_ratio_moments"], lw=1, label="second moments")
    axs[1].set_ylabel("axis ratio")
    axs[1].legend(frameon=False, fontsize=7)
    axs[2].plot(t, (psi - psi[0]) / (2 * np.pi), lw=1)
    axs[2].set_ylabel("marker phase [turns]")
    axs[2].set_xlabel("t [ms]")
    for a in axs:
        a.grid(alpha=0.3)
        if result.get("window_s"):
            w0, w1 = (v * 1e3 for v in result["window_s"])
            a.axvspan(w0, w1, color="tab:green", alpha=0.08, lw=0)
    for key, ref in result.get("references", {}).items():
        axs[0].axhline(ref["inclination_deg"], color="0.5", lw=0.7, ls="--")
        axs[1].axhline(ref["axis_ratio"], color="0.5", lw=0.7, ls="--")
    axs[0].set_title(f"{result['solver']} h = {result['h_m'] * 1e6:.3g} µm: shaded, the whole "
                     "periods averaged; dashed, the seed and Sui et al.", fontsize=8)
    fig.tight_layout()
    p2 = path.with_name(path.stem + "_series.png")
    fig.savefig(p2)
    plt.close(fig)
    out.append(p2)
    return out


def plot_kernel_mobility(result: dict, path) -> Path:
    """Rigid-body motion of stiff bodies per delta kernel (the case kernel-mobility): the
    rotation ratio (turned angle over the rigid-body angle) against the stiffness factor, one
    panel per shape, one line per kernel, the spread over the grid offsets as error bars; the
    uniform-flow speed ratio in the title."""
    plt = pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = result["summary"]
    fig, axs = plt.subplots(1, 2, figsize=(9.0, 3.8), dpi=120)
    for ax, shape in zip(axs, ("circle", "ellipse")):
        for k in result["kernels"]:
            rs = sorted((r for r in rows if r["kernel"] == k and r["shape"] == shape
                         and r["flow"] == "shear" and r["mean_ratio"] is not None),
                        key=lambda r: r["stiffness_factor"])
            if not rs:
                continue
            x = [r["stiffness_factor"] for r in rs]
            y = [r["mean_ratio"] for r in rs]
            e = [r["spread"] / 2 for r in rs]
            ax.errorbar(x, y, yerr=e, marker="o", capsize=3, label=k)
        ax.axhline(1.0, color="k", lw=0.7, ls="--")
        ax.set_xscale("log")
        ax.set_xlabel("stiffness / the seed's platelet (S and E_B)")
        ax.set_ylabel("turned angle / rigid-body angle")
        ax.set_title({"circle": "circle (rigid: γ/2)",
                      "ellipse": "ellipse 2:1 (rigid: Jeffery)"}[shape], fontsize=9)
        ax.grid(alpha=0.3, which="both")
        ax.legend(frameon=False, fontsize=8)
    uni = [r for r in rows if r["flow"] == "uniform"]
    fig.suptitle(f"{result['solver']}, h = {result['h_m'] * 1e6:.3g} µm, "
                 f"{result['shear_rate_1_s']:g} 1/s; uniform flow, speed / U: "
                 + ", ".join(f"{r['kernel']} {r['mean_ratio']:.5f}" for r in uni
                             if r["mean_ratio"] is not None), fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_rbc_stiffness(result: dict, path) -> Path:
    """The single red cell against K/G (the case rbc-stiffness): inclination, axis ratio,
    tank-treading period and the largest perimeter strain, each with the stiffest run's value
    +-2 % shaded and, where a run averaged two periods or more, the single periods' scatter as
    bars; the largest stable dt (measured and estimated) against K/G; and, when the runs carry
    their series, the inclination against time."""
    plt = pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    runs = sorted(result["runs"], key=lambda r: r["K_over_G"])
    x = np.array([r["K_over_G"] for r in runs])
    with_series = [r for r in runs if r.get("series")]
    fig, axs = plt.subplots(1, 6 if with_series else 5,
                            figsize=(19.0 if with_series else 16.0, 3.4), dpi=110)
    panels = (("inclination_deg", "inclination [°]", 1.0),
              ("axis_ratio", "axis ratio (extents)", 1.0),
              ("tank_treading_period_s", "TT period [ms]", 1e3),
              ("perimeter_drift", "largest perimeter strain [%]", 100.0))
    per_period_key = {"inclination_deg": "inclination_deg", "axis_ratio": "axis_ratio",
                      "tank_treading_period_s": "period_s"}
    stiff = max(runs, key=lambda r: r["K_over_G"])
    tol = result.get("tolerance", 0.02)
    for ax, (key, label, scale) in zip(axs, panels):
        y = np.array([np.nan if r[key] is None else r[key] * scale for r in runs])
        ax.semilogx(x, y, "o-")
        # the single periods' scatter (standard deviation of their means) where a run has two
        err = []
        for r in runs:
            v = (r.get("per_period") or {}).get(per_period_key.get(key, ""))
            err.append(float(np.std(v, ddof=1)) * scale if v and len(v) > 1 else np.nan)
        if np.isfinite(err).any():
            ax.errorbar(x, y, yerr=np.nan_to_num(err), fmt="none", ecolor="k", lw=0.8,
                        capsize=2)
        if key != "perimeter_drift" and stiff[key] is not None:
            v = stiff[key] * scale
            ax.axhspan(v * (1 - tol), v * (1 + tol), color="tab:green", alpha=0.15, lw=0)
        if key == "perimeter_drift":
            ax.set_yscale("log")
        ax.set_xlabel("K / G")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    ax = axs[4]
    st = [(r["K_over_G"], r["stability"]) for r in runs if r.get("stability")]
    if st:
        ax.loglog([s[0] for s in st], [s[1]["dt_max_s"] for s in st], "o-", label="measured")
        ax.loglog([s[0] for s in st], [s[1]["estimate_s"] for s in st], "k--", lw=0.8,
                  label="estimate c√(ρh³/E)")
    ax.loglog(x, [r["dt_s"] for r in runs], "s:", ms=4, label="run dt")
    ax.set_xlabel("K / G")
    ax.set_ylabel("dt [s]")
    ax.legend(frameon=False, fontsize=7)
    ax.grid(alpha=0.3, which="both")
    if with_series:
        ax = axs[5]
        for r in with_series:
            t = np.asarray(r["series"]["t"]) * 1e3
            th = np.degrees(np.unwrap(2 * np.asarray(r["series"]["inclination"])) / 2)
            ax.plot(t, th, lw=0.7, label=f"K/G {r['K_over_G']:.3g}")
        ax.set_xlabel("t [ms]")
        ax.set_ylabel("inclination [°]")
        ax.legend(frameon=False, fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle(f"rbc-stiffness ({result['solver']}, {result['points']} points, "
                 f"{result['shear_rate_1_s']:g} 1/s): shaded, the stiffest run ±{100 * tol:g} %"
                 "; bars, one period's scatter", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_rbc_regimes(results: list, path) -> Path:
    """The red cell's regime map (the case rbc-regimes): shear rate against the bending modulus
    E_B on log axes, circles for tank-treading, crosses for tumbling, question marks where a run
    could not tell; one colour per result (solver), each nudged sideways so both show; Sui et
    al.'s transition as a dashed line."""
    plt = pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(5.8, 4.2), dpi=120)
    marks = {"tank-treading": "o", "tumbling": "x", "undetermined": "$?$"}
    for j, res in enumerate(results):
        nudge = 1.0 + 0.06 * (j - (len(results) - 1) / 2)
        colour = f"C{j}"
        for regime, m in marks.items():
            rr = [r for r in res["runs"] if r["regime"] == regime]
            if rr:
                style = {"facecolors": "none", "edgecolors": colour} if m == "o" else \
                    {"color": colour}           # 'x' and '?' are unfilled: one colour
                ax.scatter([r["bending_modulus_dyn_cm"] * nudge for r in rr],
                           [r["shear_rate_1_s"] for r in rr], marker=m, s=60,
                           label=f"{res['solver']}: {regime}", **style)
    ax.axvline(results[0].get("sui_transition_dyn_cm", 3e-11), color="k", ls="--", lw=0.8,
               label="Sui et al. (3e-11 dyn cm)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("bending modulus E_B [dyn cm]")
    ax.set_ylabel("shear rate [1/s]")
    ax.set_title("one red cell in shear: tank-treading (o) or tumbling (x)", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(frameon=False, fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_cell_free_layer(result: dict, path) -> Path:
    """The whole-blood cell-free layer against the grid (the case cell-free-layer): left, each
    run's layer (mean of both walls, both definitions) against h with the finest run's
    membrane value +-0.5 um shaded; second, the membrane layer against time per grid; for runs
    that recorded the flow, third the channel-mean velocity (the flow rate per width) and fourth
    the wall shear rate (mean of both walls, the seed's 1100 1/s dotted) against time per grid:
    a grid on which the cells jam the channel shows it there."""
    plt = pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    runs = sorted(result["runs"], key=lambda r: r["h_m"])
    h = np.array([r["h_m"] * 1e6 for r in runs])
    flow = [r for r in runs if "wall_shear_rate_1_s" in r["series"]]
    fig, axes = plt.subplots(1, 4 if flow else 2, figsize=(18.0 if flow else 10.0, 3.6),
                             dpi=110)
    ax, bx = axes[:2]
    ax.plot(h, [r["cfl_membrane_mean_um"] for r in runs], "o-", label="by membranes")
    ax.plot(h, [r["cfl_centres_mean_um"] for r in runs], "s--", label="by centres")
    v = runs[0]["cfl_membrane_mean_um"]
    tol = result.get("tolerance_um", 0.5)
    ax.axhspan(v - tol, v + tol, color="tab:green", alpha=0.15, lw=0,
               label=f"finest ±{tol:g} µm")
    ax.set_xlabel("h [µm]")
    ax.set_ylabel("cell-free layer [µm]")
    ax.legend(frameon=False, fontsize=8)
    ax.grid(alpha=0.3)
    for r in runs:
        t = np.asarray(r["series"]["t_s"]) * 1e3
        c = np.asarray(r["series"]["cfl_um"], dtype=float)
        bx.plot(t, np.nanmean(c[:, :2], axis=1), label=f"{r['n_across']} across")
    bx.axvline(result["window_s"][0] * 1e3, color="0.5", lw=0.8, ls=":")
    bx.set_xlabel("t [ms]")
    bx.set_ylabel("layer by membranes, both walls [µm]")
    bx.legend(frameon=False, fontsize=8)
    bx.grid(alpha=0.3)
    if flow:
        vx, cx = axes[2], axes[3]
        for r in flow:
            t = np.asarray(r["series"]["t_s"]) * 1e3
            vx.plot(t, np.asarray(r["series"]["mean_velocity_m_s"], dtype=float) * 1e3,
                    label=f"{r['n_across']} across")
            g = np.asarray(r["series"]["wall_shear_rate_1_s"], dtype=float)
            cx.plot(t, g.mean(axis=1), label=f"{r['n_across']} across")
        vx.set_xlabel("t [ms]")
        vx.set_ylabel("mean velocity [mm/s]")
        vx.set_ylim(bottom=0)
        vx.legend(frameon=False, fontsize=8)
        vx.grid(alpha=0.3)
        cx.axhline(1100.0, color="0.4", lw=0.8, ls=":")
        cx.set_xlabel("t [ms]")
        cx.set_ylabel("wall shear rate, both walls [1/s]")
        cx.legend(frameon=False, fontsize=8)
        cx.grid(alpha=0.3)
    fig.suptitle(f"cell-free-layer ({result['solver']}, {100 * result['hematocrit']:g} % "
                 f"hematocrit, {result['red_cells']} red cells, preset {result['preset']})",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
