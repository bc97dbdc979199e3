"""Finding, verifying, linking and fetching the pretrained PFNN weights, and loading them as arrays.

The project never contains the weights. A *data root* is a directory laid out like the upstream release
(`network/pfnn/*.bin`, `network/character_*.bin`, `heightmaps/`, `animations/`); the *weights directory* is
its `network/pfnn`. Resolution order: an explicit directory (`--weights`), `PFNN_WEIGHTS`, the user cache.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import sys
import tempfile
import urllib.request
from collections.abc import Callable
from importlib import resources
from pathlib import Path

import numpy as np

from .layout import H_DIM, X_DIM, Y_DIM

N_BINS = 50  # phase bins in the release (bin i holds the weights at phase 2 pi i / 50)
WEIGHT_FILES = [f"{name}_{i:03d}.bin" for i in range(N_BINS) for name in ("W0", "W1", "W2", "b0", "b1", "b2")]
NORM_FILES = ["Xmean.bin", "Xstd.bin", "Ymean.bin", "Ystd.bin"]


class WeightsError(RuntimeError):
    """The weights are missing, incomplete or do not match the manifest; the message says how to fix it."""


def cache_dir() -> Path:
    """The writable per-user cache (`PFNN_CACHE`, else `$XDG_CACHE_HOME/pfnn-locomotion`, else `~/.cache/...`)."""
    if os.environ.get("PFNN_CACHE"):
        return Path(os.environ["PFNN_CACHE"]).expanduser()
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "pfnn-locomotion"


def cached_data_root() -> Path:
    """Where `link` and `fetch` put the data root in the user cache."""
    return cache_dir() / "data"


def manifest() -> dict:
    """The shipped sha256 manifest of the upstream release files (paths relative to a data root)."""
    text = resources.files("pfnn_locomotion").joinpath("data/manifest.json").read_text()
    return json.loads(text)


def _as_weights_dir(path: Path) -> Path | None:
    """Accept either a weights directory or a data root containing `network/pfnn`."""
    if (path / "Xmean.bin").is_file():
        return path
    if (path / "network" / "pfnn" / "Xmean.bin").is_file():
        return path / "network" / "pfnn"
    return None


def resolve_weights_dir(explicit: str | os.PathLike | None = None) -> Path:
    """Return the weights directory, or raise WeightsError listing every place looked and the fix."""
    tried: list[str] = []
    candidates: list[tuple[str, Path]] = []
    if explicit:
        candidates.append(("--weights", Path(explicit).expanduser()))
    if os.environ.get("PFNN_WEIGHTS"):
        candidates.append(("PFNN_WEIGHTS", Path(os.environ["PFNN_WEIGHTS"]).expanduser()))
    candidates.append(("user cache", cached_data_root()))
    for label, path in candidates:
        found = _as_weights_dir(path)
        if found is not None:
            return found.resolve()
        tried.append(f"  {label}: {path} ({'no Xmean.bin there' if path.exists() else 'does not exist'})")
    raise WeightsError(
        "PFNN weights not found. Looked in:\n" + "\n".join(tried) + "\n"
        "Fix: `pfnn-locomotion weights link DIR` for a local copy (e.g. ../shared/pfnn), "
        "`pfnn-locomotion weights fetch` to download the public release, or set PFNN_WEIGHTS=DIR."
    )


def data_root_of(weights_dir: Path) -> Path | None:
    """The data root holding this weights directory (for the character, heightmaps and clips), if any."""
    root = weights_dir.parent.parent
    return root if (root / "network").is_dir() else None


def resolve_data_file(rel: str, weights: str | os.PathLike | None = None) -> Path:
    """A file of the release other than the weights (e.g. `heightmaps/hmap_001_smooth.txt`)."""
    root = data_root_of(resolve_weights_dir(weights))
    if root is None or not (root / rel).is_file():
        raise WeightsError(
            f"data file {rel!r} not found next to the weights (data root {root}). "
            "Fix: link or fetch the whole release: `pfnn-locomotion weights link ../shared/pfnn` "
            "or `pfnn-locomotion weights fetch`."
        )
    return root / rel


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclasses.dataclass
class VerifyReport:
    """Which manifest files under `root` matched their sha256, were missing or differed (relative paths)."""

    root: Path
    ok: list[str]
    missing: list[str]
    mismatched: list[str]

    @property
    def weights_ok(self) -> bool:
        """True when every `network/pfnn/` file is present and matches."""
        bad = set(self.missing) | set(self.mismatched)
        return not any(p.startswith("network/pfnn/") for p in bad)


def verify(path: str | os.PathLike, progress: Callable[[int, int], None] | None = None) -> VerifyReport:
    """Check every manifest file present under the data root of `path` against its sha256."""
    wdir = _as_weights_dir(Path(path).expanduser())
    if wdir is None:
        raise WeightsError(f"{path}: not a weights directory or data root (no Xmean.bin, no network/pfnn/Xmean.bin)")
    root = wdir.parent.parent
    files = manifest()["files"]
    ok, missing, bad = [], [], []
    for i, entry in enumerate(files):
        rel = entry["path"]
        target = root / rel
        if not target.is_file():
            missing.append(rel)
        elif _sha256(target) != entry["sha256"]:
            bad.append(rel)
        else:
            ok.append(rel)
        if progress:
            progress(i + 1, len(files))
    return VerifyReport(root=root.resolve(), ok=ok, missing=missing, mismatched=bad)


def link(path: str | os.PathLike) -> Path:
    """Verify a local copy and point the user cache at it (a symlink, no copy). Returns the cache path."""
    report = verify(path)
    if not report.weights_ok:
        raise WeightsError(
            f"{report.root}: weights do not match the manifest "
            f"(missing {len([p for p in report.missing if 'pfnn/' in p])}, mismatched {report.mismatched[:3]})"
        )
    dest = cached_data_root()
    dest.parent.mkdir(parents=True, exist_ok=True)
    if dest.is_symlink() or dest.is_file():
        dest.unlink()
    elif dest.is_dir():
        shutil.rmtree(dest)
    dest.symlink_to(report.root, target_is_directory=True)
    return dest


def fetch(
    base_url: str | None = None, dest: Path | None = None, progress: Callable[[int, int, str], None] | None = None
) -> Path:
    """Download the release files at the pinned upstream commit into the cache, checking each sha256.

    `base_url` replaces the upstream raw-file address (`{base}/{upstream_path}`), e.g. a mirror.
    """
    man = manifest()
    up = man["upstream"]
    dest = dest or cached_data_root()
    if dest.is_symlink():
        dest.unlink()
    files = man["files"]
    for i, entry in enumerate(files):
        target = dest / entry["path"]
        if target.is_file() and _sha256(target) == entry["sha256"]:
            if progress:
                progress(i + 1, len(files), entry["path"])
            continue
        if base_url:
            url = base_url.rstrip("/") + "/" + entry["upstream_path"]
        else:
            url = up["raw_url"].format(commit=up["commit"], path=entry["upstream_path"])
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=target.parent, delete=False) as tmp:
            try:
                with urllib.request.urlopen(url, timeout=60) as resp:
                    shutil.copyfileobj(resp, tmp)
            except OSError as exc:
                os.unlink(tmp.name)
                raise WeightsError(
                    f"download of {url} failed: {exc}. Fix: check the network, or use "
                    "`pfnn-locomotion weights link DIR` with a local copy"
                ) from exc
        if _sha256(Path(tmp.name)) != entry["sha256"]:
            os.unlink(tmp.name)
            raise WeightsError(f"{url}: sha256 does not match the manifest; refusing to install it")
        os.replace(tmp.name, target)
        if progress:
            progress(i + 1, len(files), entry["path"])
    return dest


@dataclasses.dataclass(frozen=True)
class PFNNWeights:
    """The 50 phase bins of the three layers, shapes `[50, out, in]` / `[50, out]`, plus normalisation."""

    W0: np.ndarray
    b0: np.ndarray
    W1: np.ndarray
    b1: np.ndarray
    W2: np.ndarray
    b2: np.ndarray
    Xmean: np.ndarray
    Xstd: np.ndarray
    Ymean: np.ndarray
    Ystd: np.ndarray
    sha256: str

    def layers(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """`[(W [50,out,in], b [50,out]) x 3]`, the three layers' bins."""
        return [(self.W0, self.b0), (self.W1, self.b1), (self.W2, self.b2)]


def _read(path: Path, count: int) -> np.ndarray:
    if not path.is_file():
        raise WeightsError(f"{path}: missing. Fix: `pfnn-locomotion weights verify {path.parent}`")
    arr = np.fromfile(path, dtype="<f4")
    if arr.size != count:
        raise WeightsError(f"{path}: expected {count} float32 values, found {arr.size}")
    return arr


_LOADED: dict[Path, PFNNWeights] = {}


def load(weights: str | os.PathLike | None = None) -> PFNNWeights:
    """Load (once per process) the raw weights from the resolved directory."""
    wdir = resolve_weights_dir(weights)
    if wdir in _LOADED:
        return _LOADED[wdir]
    digest = hashlib.sha256()
    shapes = {
        "W0": (H_DIM, X_DIM),
        "W1": (H_DIM, H_DIM),
        "W2": (Y_DIM, H_DIM),
        "b0": (H_DIM,),
        "b1": (H_DIM,),
        "b2": (Y_DIM,),
    }
    stacks: dict[str, np.ndarray] = {k: np.empty((N_BINS,) + s, np.float32) for k, s in shapes.items()}
    for i in range(N_BINS):
        for name, shape in shapes.items():
            p = wdir / f"{name}_{i:03d}.bin"
            arr = _read(p, int(np.prod(shape)))
            digest.update(arr.tobytes())
            stacks[name][i] = arr.reshape(shape)
    norms = {}
    for name, n in (("Xmean", X_DIM), ("Xstd", X_DIM), ("Ymean", Y_DIM), ("Ystd", Y_DIM)):
        norms[name] = _read(wdir / f"{name}.bin", n)
        digest.update(norms[name].tobytes())
    w = PFNNWeights(**stacks, **norms, sha256=digest.hexdigest())
    _LOADED[wdir] = w
    return w


def catmull_rom_coefficients(phase_rad: np.ndarray) -> np.ndarray:
    """Weights `[..., 4]` of the 4 cyclic control points (at phases 2*pi*k/4) for the spline at `phase_rad`."""
    s = (np.asarray(phase_rad, np.float64) % (2 * np.pi)) / (2 * np.pi) * 4.0
    k1 = np.floor(s).astype(np.int64) % 4
    mu = s - np.floor(s)
    mu2, mu3 = mu * mu, mu * mu * mu
    basis = np.stack(
        [
            -0.5 * mu3 + mu2 - 0.5 * mu,
            1.5 * mu3 - 2.5 * mu2 + 1.0,
            -1.5 * mu3 + 2.0 * mu2 + 0.5 * mu,
            0.5 * mu3 - 0.5 * mu2,
        ],
        axis=-1,
    )
    eye = np.eye(4)
    return sum(
        (eye[(k1 + off) % 4] * basis[..., j : j + 1] for j, off in enumerate((-1, 0, 1, 2))), np.zeros(basis.shape)
    )


def bin_spline_matrix() -> np.ndarray:
    """`[50, 4]`: bin i = sum_k M[i, k] * control point k."""
    return catmull_rom_coefficients(2 * np.pi * np.arange(N_BINS) / N_BINS)


@dataclasses.dataclass(frozen=True)
class ControlPoints:
    """The 4 Catmull-Rom control points of each layer, float64, `[4, out, in]` / `[4, out]`."""

    layers: list  # [(W [4,o,i], b [4,o]) x 3]
    max_abs_error: float  # largest |bin - spline(bin phase)| over all 50 bins and parameters


def recover_control_points(w: PFNNWeights) -> ControlPoints:
    """Least-squares recovery of the 4 control points from the 50 bins (exact up to float32 rounding)."""
    M = bin_spline_matrix()
    pinv = np.linalg.pinv(M)  # [4, 50]
    layers, err = [], 0.0
    for W, b in w.layers():
        Wc = np.tensordot(pinv, W.astype(np.float64), axes=(1, 0))
        bc = pinv @ b.astype(np.float64)
        err = max(err, float(np.abs(np.tensordot(M, Wc, axes=(1, 0)) - W).max()), float(np.abs(M @ bc - b).max()))
        layers.append((Wc, bc))
    return ControlPoints(layers=layers, max_abs_error=err)


def print_progress(done: int, total: int, label: str = "") -> None:
    """A one-line progress bar on stderr."""
    width = 30
    filled = int(width * done / max(total, 1))
    sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {label[:40]:<40}")
    if done >= total:
        sys.stderr.write("\n")
    sys.stderr.flush()
