"""Float32 populations on the fine grids' lattice: plasma Poiseuille from the developed profile,
h and dt of whole_blood_{20,40}_fine (0.25 um, 3.87e-8 s) and of the quick ones (0.5 um,
1.1e-7 s), 50 um channel, 1100 1/s, TRT. The developed profile is steady to round-off in
float64; in float32 the drift is the storage's round-off. Reports max |u - u0| / max u0 and the
mean-velocity change against t."""
import sys, numpy as np, ibframe
from ibframe.scene import load_scene
def scene(h, dt, prec):
    return {"name": "p", "solver": "lbm",
            "domain": {"length": "10 um", "width": "50 um", "h": h},
            "fluid": {"viscosity": "1.2 cP", "density": "1 g/cm^3"},
            "flow": {"drive": "wall_shear_rate", "wall_shear_rate": "1100 1/s", "initial": "developed"},
            "time": {"dt": dt, "duration": "1 s"}, "lbm": {"collision": "trt", "precision": prec}}
for h, dt in (("0.5 um", "1.1e-7 s"), ("0.25 um", "3.87e-8 s")):
    res = {}
    for prec in ("float64", "float32"):
        sim = ibframe.build(load_scene(scene(h, dt, prec)))
        u0 = sim.solver.fields()["velocity"][0].astype(float).copy()
        nsteps = int(round(float(sys.argv[1]) / sim.solver.dt)) if len(sys.argv) > 1 else 100000
        out = []
        chunk = nsteps // 10
        for c in range(10):
            for _ in range(chunk):
                sim.solver.step(None, want_velocity=False)
            u = sim.solver.fields()["velocity"][0].astype(float)
            out.append((sim.solver.t, np.max(np.abs(u - u0)) / np.max(u0), u.mean() / u0.mean() - 1))
        res[prec] = out
        print(h, dt, prec, f"{nsteps} steps to t = {sim.solver.t*1e3:.3f} ms")
        for t, e, m in out:
            print(f"   t {t*1e3:8.3f} ms  max|u-u0|/max u0 {e:.3e}  mean change {m:+.3e}")
