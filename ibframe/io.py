"""HDF5 output. Layout (all values SI; readable with plain h5py):

    /                      attrs: ibframe_version, git_revision, solver, scene (JSON text,
                           quantities as 'value unit'), scene_name, created (ISO time),
                           solver_report (JSON: tau, Mach, ...), dt [s], wall_seconds,
                           structure_reports (JSON: per structure, e.g. a tethered wall's
                           largest marker displacement [m] and slip velocity [m/s])
    /grid/x   (nx,)        node x-coordinates [m]   (cell centres, x = (i + 1/2) h)
    /grid/y   (ny,)        node y-coordinates [m]   (physical rows only, y = (j + 1/2) h)
    /frames/time  (nf,)    simulated time of each frame [s]
    /frames/step  (nf,)    step index of each frame
    /frames/velocity (nf, 2, ny, nx)   velocity [m/s]; component 0 = x, 1 = y
    /frames/density  (nf, ny, nx)      density [kg/m^3]

With cells (one entry per output frame, same times as /frames/time):

    /cells/kind      (nc,)           'rbc' | 'platelet' | 'ellipse'
    /cells/offsets   (nc + 1,)       cell i owns markers offsets[i] .. offsets[i+1]-1
    /cells/centroid  (nf, nc, 2) [m]; /cells/area (nf, nc) [m^2]; /cells/perimeter [m];
    /cells/inclination (nf, nc) [rad] major axis vs +x; /cells/axis_ratio (nf, nc);
    /cells/phase (nf, nc) [rad] tank-treading phase (marker 0 about the centroid);
    /cells/max_stretch (nf, nc); /markers/X (nf, N, 2) [m] marker positions (x wrapped into
    the periodic box)

Each dataset carries a ``units`` attribute. Frames are appended as the run goes and the file is
flushed after each frame, so a frame once written survives a crash of the run.

Watching a run: from its first frame on, the file is in HDF5's single-writer/multiple-reader
(SWMR) mode, so another process can read the frames written so far while the run goes on:
``h5py.File(path, "r", swmr=True)`` (call ``dataset.refresh()`` to see newer frames; the frame
axis of the datasets may differ by one while a frame is being appended). A run that ended
normally (or by Ctrl-C) closes the file, which plain ``h5py.File(path)`` then opens. A run killed
outright leaves the file marked "open for writing": ``swmr=True`` readers still read it, and
``ibframe run --restart`` clears the mark, and sets the superblock's end of allocated space to
max(itself, the file's size), which a writer killed in mid-flush can leave short of its last
chunks or past the end (:func:`clear_swmr_mark`), once it has checked that the process that wrote
it is gone and that the frames it keeps are all in the file.
"""
from __future__ import annotations

import datetime
import json
import os
import socket
import subprocess
from pathlib import Path

import h5py
import numpy as np

from .errors import SimulationError


def package_version() -> str:
    from importlib import metadata
    try:
        return metadata.version("ibframe")
    except metadata.PackageNotFoundError:
        return "unknown"


def git_revision() -> str:
    """The git revision of the source tree the package runs from ('unknown' outside a checkout);
    '+dirty' is appended when the tree has uncommitted changes."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                             text=True, timeout=5)
        if rev.returncode != 0:
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=5)
        return rev.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


_FIELD_UNITS = {"velocity": "m/s", "density": "kg/m^3"}


def _lookup3(data: bytes, initval: int = 0) -> int:
    """Bob Jenkins' lookup3 ``hashlittle`` (public domain, 2006), the checksum HDF5 puts on its
    version 2/3 superblocks (HDF5 file format specification, "Superblock", checksum field)."""
    M = 0xFFFFFFFF

    def rot(x, k):
        return ((x << k) | (x >> (32 - k))) & M

    n = len(data)
    a = b = c = (0xDEADBEEF + n + initval) & M
    i = 0
    while n - i > 12:
        a = (a + int.from_bytes(data[i:i + 4], "little")) & M
        b = (b + int.from_bytes(data[i + 4:i + 8], "little")) & M
        c = (c + int.from_bytes(data[i + 8:i + 12], "little")) & M
        a = (a - c) & M; a ^= rot(c, 4); c = (c + b) & M    # noqa: E702  (lookup3 "mix")
        b = (b - a) & M; b ^= rot(a, 6); a = (a + c) & M    # noqa: E702
        c = (c - b) & M; c ^= rot(b, 8); b = (b + a) & M    # noqa: E702
        a = (a - c) & M; a ^= rot(c, 16); c = (c + b) & M   # noqa: E702
        b = (b - a) & M; b ^= rot(a, 19); a = (a + c) & M   # noqa: E702
        c = (c - b) & M; c ^= rot(b, 4); b = (b + a) & M    # noqa: E702
        i += 12
    tail = data[i:] + bytes(12 - (n - i))
    if n - i == 0:
        return c
    a = (a + int.from_bytes(tail[0:4], "little")) & M
    b = (b + int.from_bytes(tail[4:8], "little")) & M
    c = (c + int.from_bytes(tail[8:12], "little")) & M
    c ^= b; c = (c - rot(b, 14)) & M                        # noqa: E702  (lookup3 "final")
    a ^= c; a = (a - rot(c, 11)) & M                        # noqa: E702
    b ^= a; b = (b - rot(a, 25)) & M                        # noqa: E702
    c ^= b; c = (c - rot(b, 16)) & M                        # noqa: E702
    a ^= c; a = (a - rot(c, 4)) & M                         # noqa: E702
    b ^= a; b = (b - rot(a, 14)) & M                        # noqa: E702
    c ^= b; c = (c - rot(b, 24)) & M                        # noqa: E702
    return c


_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _superblock(path):
    """(bytes of the version 2/3 superblock at offset 0, its length) or None."""
    with open(path, "rb") as fh:
        head = fh.read(12 + 4 * 32 + 4)         # the longest: offsets of 32 bytes
    if len(head) < 16 or head[:8] != _SIGNATURE or head[8] not in (2, 3) \
            or head[9] not in (2, 4, 8, 16, 32):
        return None
    n = 12 + 4 * head[9] + 4          # fixed fields, four addresses, checksum
    return (head[:n], n) if len(head) >= n else None


def superblock_checksum_ok(path) -> bool:
    """Whether the stored checksum of a version 2/3 superblock matches :func:`_lookup3`."""
    sb = _superblock(path)
    if sb is None:
        return False
    data, n = sb
    return int.from_bytes(data[n - 4:n], "little") == _lookup3(data[:n - 4])


def open_for_reading(path):
    """An h5py.File of a run's output, read-only: plainly when no run is writing it (so that
    HDF5 checks it is whole: a truncated copy is refused), in SWMR mode when a run is writing
    it (or was killed while it did). A file whose writer is alive may look truncated for a
    moment (the superblock's end of file ahead of the bytes written): read in SWMR mode, which
    does not check the end."""
    import h5py
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        if "truncated" in str(exc) and being_written(path) is None:
            raise
        return h5py.File(path, "r", swmr=True)


def clear_swmr_mark(path) -> bool:
    """Clear the "file open for writing" flags that a SWMR writer killed before it closed the
    file leaves in the superblock (what HDF5's ``h5clear -s`` does: the consistency-flags byte
    set to 0 and the superblock checksum recomputed), and make the superblock's end of allocated
    space (EOA) cover every byte of the file: EOA = max(EOA, EOF), the file padded with zeros up
    to an EOA beyond its end (HDF5's ``h5clear --increment=C`` sets max(EOA, EOF) + C). A writer
    killed while it flushed a frame can leave its superblock with an EOA short of chunks that
    the file's index already points to, or ahead of the bytes it had written. Left short, HDF5
    allocates new space over those chunks on reopening ("addr overflow" errors when the datasets
    close, and a damaged file); left ahead, it refuses to open the file ("truncated file"). Call
    only when the writer is gone. Returns whether anything was changed."""
    sb = _superblock(path)
    if sb is None or sb[0][11] == 0:
        return False
    data = bytearray(sb[0])
    data[11] = 0
    o = data[9]                     # size of offsets: base address, extension address, EOA
    base = int.from_bytes(data[12:12 + o], "little")
    eoa = int.from_bytes(data[12 + 2 * o:12 + 3 * o], "little")      # relative to the base
    eof = os.path.getsize(path) - base
    eoa_new = max(eoa, eof)
    data[12 + 2 * o:12 + 3 * o] = eoa_new.to_bytes(o, "little")
    # zeros past the end: space the killed writer had allocated
    _write_superblock(path, data, pad_to=base + eoa_new if eof < eoa_new else None)
    return True


def _write_superblock(path, data: bytearray, pad_to: "int | None" = None) -> None:
    """Write the version 2/3 superblock ``data`` (as :func:`_superblock` returns it, edited) at
    offset 0 with its checksum recomputed, the file first padded with zeros to ``pad_to``
    bytes if given; flushed to disk."""
    n = len(data)
    data[n - 4:n] = _lookup3(bytes(data[:n - 4])).to_bytes(4, "little")
    with open(path, "r+b") as fh:
        if pad_to is not None:
            fh.truncate(pad_to)
        fh.write(bytes(data))
        fh.flush()
        os.fsync(fh.fileno())


def being_written(path) -> "int | None":
    """The process id of a live run writing ``path`` now (the file carries the "open for
    writing" mark and its writer is alive on this host), else None."""
    return _writer_alive(path) if _marked(path) else None


def _kept_data_past_end(path, frames: int) -> "str | None":
    """For a killed writer's file: which chunk of its first ``frames`` frames (those a restart
    keeps) lies past the end of the file, as text, or None when all of them are in it. Such a
    file was cut short (a copy, a full disk), not only left with a stale superblock, and padding
    it (:func:`clear_swmr_mark`) would turn those frames into zeros without a word. Read in SWMR
    mode, which does not check the superblock's end; a file that does not open is reported."""
    size = os.path.getsize(path)
    found = []

    def visit(name, obj):
        if found or not isinstance(obj, h5py.Dataset) or obj.chunks is None \
                or not obj.maxshape or obj.maxshape[0] is not None:
            return
        for k in range(obj.id.get_num_chunks()):
            info = obj.id.get_chunk_info(k)
            if info.chunk_offset[0] < frames and info.byte_offset + info.size > size:
                found.append(f"/{name} of frame {info.chunk_offset[0]} ends at byte "
                             f"{info.byte_offset + info.size}, past the file's {size}")
                return
    try:
        with h5py.File(path, "r", swmr=True) as f:
            f.visititems(visit)
    except (OSError, RuntimeError, KeyError) as exc:
        return f"it does not open ({exc})"
    return found[0] if found else None


def _marked(path) -> bool:
    """Whether ``path`` carries the "open for writing" mark of a SWMR writer."""
    sb = _superblock(path) if Path(path).is_file() else None
    return sb is not None and sb[0][11] != 0


def _writer_alive(path) -> "int | None":
    """The process id of the run that is writing ``path`` if it is still alive on this host."""
    import socket
    try:
        with h5py.File(path, "r", swmr=True) as f:
            pid, host = int(f.attrs.get("writer_pid", -1)), str(f.attrs.get("writer_host", ""))
    except (OSError, ValueError):
        return None
    if pid <= 0 or host != socket.gethostname() or pid == os.getpid():
        return None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:
        return pid
    return pid


class OutputWriter:
    """Appends frames of Eulerian fields to one HDF5 file.

    Parameters
    ----------
    path : output file (its folder is created).
    scene_json : the scene as JSON text. solver_report : dict of solver numbers.
    x, y : node coordinates [m]. fields : names of the fields to save.
    """

    def __init__(self, path, scene_json: str, solver_name: str, solver_report: dict,
                 x: np.ndarray, y: np.ndarray, fields=("velocity", "density"), dt: float = 0.0):
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.f = h5py.File(self.path, "w", libver="latest")
        except OSError as exc:
            raise SimulationError(f"output file {str(self.path)!r}: cannot be written ({exc})") from None
        self._swmr = False
        f = self.f
        f.attrs["writer_pid"] = os.getpid()
        f.attrs["writer_host"] = socket.gethostname()
        f.attrs["wall_seconds"] = 0.0
        f.attrs["ibframe_version"] = package_version()
        f.attrs["git_revision"] = git_revision()
        f.attrs["solver"] = solver_name
        f.attrs["scene"] = scene_json
        f.attrs["scene_name"] = json.loads(scene_json).get("name", "")
        f.attrs["created"] = datetime.datetime.now(datetime.timezone.utc).isoformat()
        f.attrs["solver_report"] = json.dumps(solver_report, default=float)
        f.attrs["dt"] = dt
        g = f.create_group("grid")
        for name, arr in (("x", x), ("y", y)):
            d = g.create_dataset(name, data=np.asarray(arr, dtype=np.float64))
            d.attrs["units"] = "m"
        fr = f.create_group("frames")
        t = fr.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8")
        t.attrs["units"] = "s"
        fr.create_dataset("step", shape=(0,), maxshape=(None,), dtype="i8")
        self.fields = tuple(fields)
        ny, nx = len(y), len(x)
        shapes = {"velocity": (2, ny, nx), "density": (ny, nx)}
        for name in self.fields:
            shp = shapes[name]
            d = fr.create_dataset(name, shape=(0,) + shp, maxshape=(None,) + shp, dtype="f8",
                                  chunks=(1,) + shp)
            d.attrs["units"] = _FIELD_UNITS[name]
        f.flush()
        self.n_frames = 0

    @classmethod
    def reopen(cls, path, frames: int) -> "OutputWriter":
        """Open an existing run file to append after its first ``frames`` frames (frames written
        after a checkpoint, before a crash, are dropped so none is duplicated)."""
        self = cls.__new__(cls)
        self.path = Path(path)
        self._swmr = False
        try:
            self.f = h5py.File(self.path, "a", libver="latest")
        except OSError as exc:
            # a writer killed outright leaves its mark, and may leave the superblock's end of
            # allocated space ahead of the bytes it wrote, which HDF5 reports first
            killed = "already open for write" in str(exc) or (
                "truncated" in str(exc) and _marked(self.path))
            if not killed:
                raise SimulationError(f"output file {str(self.path)!r}: cannot be reopened "
                                      f"({exc})") from None
            pid = _writer_alive(self.path)
            if pid is not None:
                raise SimulationError(f"output file {str(self.path)!r} is being written by "
                                      f"process {pid}; stop that run first") from None
            cut = _kept_data_past_end(self.path, frames)
            if cut is not None:
                raise SimulationError(f"output file {str(self.path)!r} is truncated: {cut}; it "
                                      "cannot be continued (a copy taken while it was written, "
                                      "or a full disk?)") from None
            clear_swmr_mark(self.path)       # its writer was killed before it closed the file
            try:
                self.f = h5py.File(self.path, "a", libver="latest")
            except OSError as exc2:
                raise SimulationError(f"output file {str(self.path)!r}: cannot be reopened "
                                      f"({exc2})") from None
        self.f.attrs["writer_pid"] = os.getpid()
        self.f.attrs["writer_host"] = socket.gethostname()
        fr = self.f["frames"]
        self.fields = tuple(k for k in ("velocity", "density") if k in fr)
        for k in fr:
            fr[k].resize(frames, axis=0)
        if "cells" in self.f:
            for k in self._CELL_UNITS:
                self.f["cells"][k].resize(frames, axis=0)
            self.f["markers/X"].resize(frames, axis=0)
        self.n_frames = frames
        self.f.flush()
        return self

    def _start_swmr(self) -> None:
        """Switch to SWMR mode (readers in other processes see the frames written so far); no
        dataset can be created after this, so it is done at the first frame."""
        if not self._swmr:
            try:
                self.f.swmr_mode = True
            except (OSError, ValueError):
                pass                        # a file in an older format: no live readers
            self._swmr = True

    def write_frame(self, t: float, step: int, fields: dict) -> None:
        """Append one frame (fields in SI, physical rows only) and flush."""
        self._start_swmr()
        fr = self.f["frames"]
        n = self.n_frames
        try:
            # the fields first, the time last: a reader in another process (SWMR) that takes
            # the frames listed in /frames/time never sees a frame whose fields are not written.
            # Each field is flushed on its own before /frames/time grows: a file-wide flush
            # writes the datasets' metadata in an order of HDF5's choosing, and a reader could
            # then see the new time before the new field (CI saw 94 velocity frames beside 95
            # times).
            for name in self.fields:
                fr[name].resize(n + 1, axis=0)
                fr[name][n] = fields[name]
                fr[name].flush()
            fr["step"].resize(n + 1, axis=0)
            fr["step"][n] = step
            fr["step"].flush()
            fr["time"].resize(n + 1, axis=0)
            fr["time"][n] = t
            self.f.flush()
        except OSError as exc:
            raise SimulationError(f"output file {str(self.path)!r}: writing frame {n} failed "
                                  f"({exc}); frames 0..{n - 1} are kept") from None
        self.n_frames = n + 1

    _CELL_UNITS = {"centroid": "m", "area": "m^2", "perimeter": "m", "inclination": "rad",
                   "axis_ratio": "1", "phase": "rad", "max_stretch": "1"}

    def enable_cells(self, kinds, offsets) -> None:
        """Create the /cells and /markers groups (call once, before the first frame)."""
        g = self.f.create_group("cells")
        g.create_dataset("kind", data=np.array(kinds, dtype="S16"))
        g.create_dataset("offsets", data=np.asarray(offsets, dtype=np.int64))
        # XDMF "Mixed" topology of the outlines: [3 (polygon), n, ids...] per cell
        topo = []
        for a, b in zip(offsets[:-1], offsets[1:]):
            topo += [3, int(b - a)] + list(range(int(a), int(b)))
        self.f.create_group("xdmf").create_dataset("cell_topology",
                                                   data=np.asarray(topo, dtype=np.int64))
        nc, N = len(kinds), int(offsets[-1])
        for k, u in self._CELL_UNITS.items():
            shp = (nc, 2) if k == "centroid" else (nc,)
            d = g.create_dataset(k, shape=(0,) + shp, maxshape=(None,) + shp, dtype="f8")
            d.attrs["units"] = u
        m = self.f.create_group("markers")
        d = m.create_dataset("X", shape=(0, N, 2), maxshape=(None, N, 2), dtype="f8",
                             chunks=(1, N, 2))
        d.attrs["units"] = "m"
        self._cells = True

    def write_cells(self, diag: dict, X) -> None:
        """Append one frame of per-cell diagnostics and marker positions, then flush."""
        g = self.f["cells"]
        n = g["area"].shape[0]
        for k in self._CELL_UNITS:
            g[k].resize(n + 1, axis=0)
            g[k][n] = diag[k]
        d = self.f["markers/X"]
        d.resize(n + 1, axis=0)
        d[n] = X
        self.f.flush()

    def set_attr(self, key: str, value) -> None:
        self.f.attrs[key] = value

    def close(self) -> None:
        if self.f:
            self.f.close()
            try:
                write_xdmf(self.path)
            except OSError:
                pass  # the HDF5 file is what counts; the sidecar can be rewritten


def _slab(start, count, full, path):
    """XDMF HyperSlab DataItem selecting ``count`` at ``start`` of the HDF5 dataset ``path``."""
    n = len(full)
    dims = " ".join(str(c) for c in count if c != 1) or "1"
    sel = " ".join(map(str, start)) + "  " + " ".join(["1"] * n) + "  " + " ".join(map(str, count))
    return (f'<DataItem ItemType="HyperSlab" Dimensions="{dims}" Type="HyperSlab">'
            f'<DataItem Dimensions="3 {n}" Format="XML">{sel}</DataItem>'
            f'<DataItem Dimensions="{" ".join(map(str, full))}" NumberType="Float" Precision="8" '
            f'Format="HDF">{path}</DataItem></DataItem>')


def write_xdmf(h5_path) -> Path:
    """Write ``<run>.xdmf`` beside the HDF5 file so ParaView opens the fields and the cell
    outlines over time without conversion (XDMF 2, read by VTK's vtkXdmfReader and both of
    ParaView's XDMF readers: a temporal collection of 2DCoRectMesh grids
    with u_x, u_y, density as hyperslabs of /frames/*, and one of polygon outlines from
    /markers/X). Returns the sidecar's path."""
    h5_path = Path(h5_path)
    out = h5_path.with_suffix(".xdmf")
    name = h5_path.name
    with h5py.File(h5_path, "r") as f:
        t = [float(v) for v in f["frames/time"][...]]
        x = [float(v) for v in f["grid/x"][...]]
        y = [float(v) for v in f["grid/y"][...]]
        nf, ny, nx = len(t), len(y), len(x)
        h = (x[1] - x[0]) if nx > 1 else (y[1] - y[0])
        fields = [k for k in ("velocity", "density") if k in f["frames"]]
        cells = "markers" in f
        if cells:
            ncell = len(f["cells/kind"])
            N = f["markers/X"].shape[1]
            ntopo = len(f["xdmf/cell_topology"])
            ncf = f["markers/X"].shape[0]
    L = ['<?xml version="1.0" ?>', '<Xdmf Version="2.0">', "<Domain>",
         '<Grid Name="fluid" GridType="Collection" CollectionType="Temporal">']
    for i in range(nf):
        L.append(f'<Grid Name="fluid_{i}" GridType="Uniform"><Time Value="{t[i]!r}"/>')
        L.append(f'<Topology TopologyType="2DCoRectMesh" Dimensions="{ny} {nx}"/>')
        L.append('<Geometry GeometryType="ORIGIN_DXDY">'
                 f'<DataItem Dimensions="2" Format="XML">{y[0]!r} {x[0]!r}</DataItem>'
                 f'<DataItem Dimensions="2" Format="XML">{h!r} {h!r}</DataItem></Geometry>')
        if "velocity" in fields:
            for c, comp in enumerate(("u_x", "u_y")):
                L.append(f'<Attribute Name="{comp}" AttributeType="Scalar" Center="Node">'
                         + _slab((i, c, 0, 0), (1, 1, ny, nx), (nf, 2, ny, nx),
                                 f"{name}:/frames/velocity") + "</Attribute>")
        if "density" in fields:
            L.append('<Attribute Name="density" AttributeType="Scalar" Center="Node">'
                     + _slab((i, 0, 0), (1, ny, nx), (nf, ny, nx), f"{name}:/frames/density")
                     + "</Attribute>")
        L.append("</Grid>")
    L.append("</Grid>")
    if cells:
        L.append('<Grid Name="cells" GridType="Collection" CollectionType="Temporal">')
        for i in range(ncf):
            L.append(f'<Grid Name="cells_{i}" GridType="Uniform"><Time Value="{t[i]!r}"/>')
            L.append(f'<Topology TopologyType="Mixed" NumberOfElements="{ncell}">'
                     f'<DataItem Dimensions="{ntopo}" NumberType="Int" Precision="8" '
                     f'Format="HDF">{name}:/xdmf/cell_topology</DataItem></Topology>')
            L.append('<Geometry GeometryType="XY">'
                     + _slab((i, 0, 0), (1, N, 2), (ncf, N, 2), f"{name}:/markers/X")
                     .replace(f'Dimensions="{N} 2" Type', f'Dimensions="{N} 2" Type')
                     + "</Geometry>")
            for key in ("area", "axis_ratio", "inclination"):
                L.append(f'<Attribute Name="{key}" AttributeType="Scalar" Center="Cell">'
                         + _slab((i, 0), (1, ncell), (ncf, ncell), f"{name}:/cells/{key}")
                         + "</Attribute>")
            L.append("</Grid>")
        L.append("</Grid>")
    L += ["</Domain>", "</Xdmf>"]
    out.write_text("\n".join(L) + "\n")
    return out


def read_frames(path) -> dict:
    """Load a run's output into numpy arrays (for plotting and tests)."""
    with h5py.File(path, "r") as f:
        out = {k: f["frames"][k][...] for k in f["frames"]}
        out["x"] = f["grid/x"][...]
        out["y"] = f["grid/y"][...]
        out["attrs"] = dict(f.attrs)
    return out
