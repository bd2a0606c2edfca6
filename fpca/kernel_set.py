"""KernelSet: the learned motion kernels as an immutable, hashed, storable value.

A kernel set holds every class's :class:`~fpca.kernels.ClassKernels` (and the pooled ones). It is
serialised to one ``.npz`` of arrays plus a JSON header; its ``digest`` (SHA-256 of that content) names
the version, so two kernel sets with the same digest are the same kernels.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fpca.errors import InputError
from fpca.functional import BSplineBasis
from fpca.io.atomic import atomic_write_bytes, atomic_write_text
from fpca.kernels import POOLED, ClassKernels, MotionKernels, PostureKernel

FORMAT = "fpca-kernel-set/1"
FILE_NAME = "kernel_set.npz"
SUMMARY_NAME = "kernel_set.json"


@dataclass(frozen=True, eq=False)
class KernelSet:
    """Kernels per class plus pooled, and what they were learned from.

    Attributes
    ----------
    classes : dict label -> ClassKernels (``"*"`` is the pooled set)
    posture_variance_ratio : array, shape (n_dof,), joint-space variance share of every principal posture
    info : free-form JSON-able description (source, motion, parameters)
    """

    classes: dict[str, ClassKernels]
    posture_variance_ratio: np.ndarray
    info: dict[str, object] = field(default_factory=dict)

    @classmethod
    def from_estimator(cls, kernels: MotionKernels, info: dict[str, object] | None = None) -> KernelSet:
        kernels._check_fitted()
        classes = {POOLED: kernels.pooled_, **kernels.classes_}
        params = {"n_postures": kernels.pooled_.n_postures, "n_harmonics": kernels.n_harmonics,
                  "n_basis": kernels.basis_.n_basis, "order": kernels.basis_.order, "n_frames": kernels.n_frames_,
                  "lam": [float(x) for x in kernels.lams_]}
        ratio = np.asarray(kernels.postures_.all_variance_ratio_, dtype=np.float64)
        return cls(classes, ratio, {"parameters": params, **(info or {})})

    @property
    def labels(self) -> tuple[str, ...]:
        """Class labels (without the pooled entry)."""
        return tuple(k for k in self.classes if k != POOLED)

    def __getitem__(self, label: str) -> ClassKernels:
        if label not in self.classes:
            raise InputError(f"unknown motion class {label!r}; known: {sorted(self.labels)}", field="label")
        return self.classes[label]

    # ---------------------------------------------------------------- serialisation
    def _arrays(self) -> dict[str, np.ndarray]:
        arrays: dict[str, np.ndarray] = {"posture_variance_ratio": self.posture_variance_ratio}
        header: dict[str, object] = {"format": FORMAT, "info": self.info, "classes": []}
        for i, (label, ck) in enumerate(self.classes.items()):
            p = f"c{i}_"
            arrays.update({p + "mean_posture": ck.mean_posture, p + "postures": ck.postures, p + "scores": ck.scores})
            for k, pk in enumerate(ck.kernels):
                arrays.update({f"{p}k{k}_mean": pk.mean, f"{p}k{k}_harmonics": pk.harmonics,
                               f"{p}k{k}_eigenvalues": pk.eigenvalues, f"{p}k{k}_evr": pk.explained_variance_ratio})
            header["classes"].append({  # type: ignore[attr-defined]
                "label": label, "prefix": p, "n_postures": ck.n_postures, "lams": [pk.lam for pk in ck.kernels],
                "basis": {"n_basis": ck.basis.n_basis, "domain": list(ck.basis.domain), "order": ck.basis.order},
                "trial_names": list(ck.trial_names), "duration": ck.duration, "dof_names": list(ck.dof_names),
                "units": list(ck.units)})
        arrays["header"] = np.frombuffer(json.dumps(header, sort_keys=True).encode(), dtype=np.uint8)
        return dict(sorted(arrays.items()))

    def to_bytes(self) -> bytes:
        buf = io.BytesIO()
        np.savez(buf, **self._arrays())  # type: ignore[arg-type]
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes, source: str = "<bytes>") -> KernelSet:
        try:
            npz = np.load(io.BytesIO(data), allow_pickle=False)
            header = json.loads(bytes(npz["header"]).decode())
        except (ValueError, KeyError, OSError, json.JSONDecodeError) as exc:
            raise InputError(f"not a kernel set file ({exc})", source=source) from None
        if header.get("format") != FORMAT:
            raise InputError(f"unsupported kernel set format {header.get('format')!r}; expected {FORMAT}",
                             source=source, field="format")
        classes: dict[str, ClassKernels] = {}
        try:
            for c in header["classes"]:
                p, b = c["prefix"], c["basis"]
                kernels = tuple(
                    PostureKernel(npz[f"{p}k{k}_mean"], npz[f"{p}k{k}_harmonics"], npz[f"{p}k{k}_eigenvalues"],
                                  npz[f"{p}k{k}_evr"], float(c["lams"][k])) for k in range(c["n_postures"]))
                classes[c["label"]] = ClassKernels(
                    label=c["label"], basis=BSplineBasis(n_basis=b["n_basis"], domain=tuple(b["domain"]),
                                                         order=b["order"]),
                    mean_posture=npz[p + "mean_posture"], postures=npz[p + "postures"], kernels=kernels,
                    scores=npz[p + "scores"], trial_names=tuple(c["trial_names"]), duration=float(c["duration"]),
                    dof_names=tuple(c["dof_names"]), units=tuple(c["units"]))
        except KeyError as exc:
            raise InputError(f"kernel set is incomplete: missing {exc}", source=source) from None
        return cls(classes, npz["posture_variance_ratio"], header.get("info", {}))

    @property
    def digest(self) -> str:
        """SHA-256 of the content (array names, dtypes, shapes and values): the version id of these kernels.

        Computed over the arrays rather than the ``.npz`` bytes, whose zip entries carry timestamps.
        """
        h = hashlib.sha256()
        for name, arr in self._arrays().items():
            a = np.ascontiguousarray(arr)
            h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
            h.update(a.tobytes())
        return h.hexdigest()

    def save(self, directory: str | Path) -> Path:
        """Write ``kernel_set.npz`` and a readable ``kernel_set.json`` summary (atomically)."""
        directory = Path(directory)
        data = self.to_bytes()
        atomic_write_bytes(directory / FILE_NAME, data)
        atomic_write_text(directory / SUMMARY_NAME, json.dumps(self.summary(), indent=2))
        return directory / FILE_NAME

    @classmethod
    def load(cls, path: str | Path) -> KernelSet:
        """Read a kernel set from its ``.npz`` file or the directory holding it."""
        path = Path(path)
        if path.is_dir():
            path = path / FILE_NAME
        if not path.exists():
            raise InputError("no kernel set here (run `fpca analyze --out DIR` first)", source=path)
        return cls.from_bytes(path.read_bytes(), source=str(path))

    def summary(self) -> dict[str, object]:
        """JSON-able description: classes, trial counts, eigenvalue shares, digest."""
        return {
            "format": FORMAT, "digest": self.digest, "info": self.info,
            "posture_variance_ratio": [float(x) for x in self.posture_variance_ratio],
            "classes": {label: {"n_trials": len(ck.trial_names), "n_postures": ck.n_postures,
                                "n_harmonics": ck.n_harmonics, "duration_s": ck.duration,
                                "explained_variance_ratio": [[float(x) for x in pk.explained_variance_ratio]
                                                             for pk in ck.kernels]}
                        for label, ck in self.classes.items()},
        }
