"""The fine 40 % scene for 2 ms in float64 and float32, compared frame by frame. Run first:
    ibframe run examples/whole_blood_40_fine.toml --set time.duration='"2 ms"' \
        --set lbm.precision='"P"' --set output.interval='"0.5 ms"' --threads 1 --output D/P
for P in float64, float32; then: python compare_2ms.py D"""
import sys, h5py, numpy as np
from ibframe.blood import blood_series
d = sys.argv[1].rstrip("/") + "/"
a, b = (blood_series(d + p + "/whole_blood_40_fine.h5") for p in ("float64", "float32"))
for k in ("cfl_membrane_bottom", "cfl_membrane_top", "cfl_centres_bottom", "cfl_centres_top",
          "wall_gap_bottom", "wall_gap_top"):
    print(f"{k} [um]: float64 {[round(float(v) * 1e6, 4) for v in a[k]]}  float32 {[round(float(v) * 1e6, 4) for v in b[k]]}"
          f"  largest difference {np.max(np.abs(np.subtract(a[k], b[k]))) * 1e6:.2g}")
for k in ("wall_shear_rate_bottom", "wall_shear_rate_top"):
    print(f"{k} [1/s]: float64 {np.round(a[k], 2).tolist()}  float32 {np.round(b[k], 2).tolist()}")
print("mean velocity [mm/s]:", np.round(np.multiply(a["mean_velocity"], 1e3), 4).tolist(),
      "largest relative difference", f"{np.max(np.abs(np.divide(b['mean_velocity'], a['mean_velocity']) - 1)):.2g}")
print("platelets' y, largest difference [um]:", f"{np.max(np.abs(np.subtract(a['platelet_y'], b['platelet_y']))) * 1e6:.2g}")
with h5py.File(d + "float64/whole_blood_40_fine.h5") as f, h5py.File(d + "float32/whole_blood_40_fine.h5") as g:
    print("markers at 2 ms, largest difference [um]:", f"{np.max(np.abs(f['markers/X'][-1] - g['markers/X'][-1])) * 1e6:.2g}")
    u, v = f["frames/velocity"][-1], g["frames/velocity"][-1]
    print("velocity at 2 ms, largest difference / largest speed:", f"{np.max(np.abs(u - v)) / np.max(np.abs(u)):.2g}")
