"""KernelSet: the learned motion kernels as an immutable, hashed, storable value.

A kernel set holds every class's :class:`~fpca.motion_kernels.ClassKernels` (and the pooled ones). It is
serialised to one ``.npz`` of arrays plus a JSON header. Its ``digest`` (SHA-256) covers everything that
changes a plan or a classification (every array, the class labels, DOF names and units, the basis, the
smoothing parameters, durations, the classifier with its outlier thresholds) and nothing else (not the
provenance in ``info``, not trial names), so the same kernels have the same digest wherever they were learned.

The file format carries a version (``fpca-kernel-set/3``: version 2 plus the optional phase part, the
amplitude-phase kernels of :mod:`fpca.registration`); files of versions 1 and 2 still load (and plan with
``map``). A kernel set without a phase part has the digest it had as version 2.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from fpca.arrays import FloatArray, read_only
from fpca.errors import DataNotFoundError, InputError
from fpca.functional import BSplineBasis
from fpca.io.atomic import atomic_write_bytes, atomic_write_text
from fpca.motion_kernels import POOLED, ClassKernels, MotionKernels, PostureKernel
from fpca.registration.phase import PhaseKernels, PhaseModel

FORMAT = "fpca-kernel-set/3"
READABLE_FORMATS = ("fpca-kernel-set/1", "fpca-kernel-set/2", FORMAT)
DEFAULT_OBJECTIVE = "map"
FILE_NAME = "kernel_set.npz"
SUMMARY_NAME = "kernel_set.json"


def _frozen_json(value: Any) -> Any:
    """A deep, immutable copy of JSON-like data (mappings become read-only, lists tuples)."""
    if isinstance(value, Mapping):
        return MappingProxyType({str(k): _frozen_json(v) for k, v in value.items()})
    if isinstance(value, list | tuple):
        return tuple(_frozen_json(v) for v in value)
    return value


def _plain_json(value: Any) -> Any:
    """The JSON-able (mutable) form of :func:`_frozen_json` data."""
    if isinstance(value, Mapping):
        return {k: _plain_json(v) for k, v in value.items()}
    if isinstance(value, tuple | list):
        return [_plain_json(v) for v in value]
    return value


@dataclass(frozen=True, eq=False)
class KernelSet:
    """Kernels per class plus pooled, and what they were learned from. Immutable: read-only arrays and
    mappings; the digest is computed once.

    Attributes
    ----------
    classes : read-only mapping label -> ClassKernels (``"*"`` is the pooled set)
    posture_variance_ratio : array, shape (n_dof,), joint-space variance share of every principal posture
    info : read-only JSON-like description (source, motion, parameters, provenance); not in the digest
    classifier : read-only JSON-like description of the nearest-centroid classifier on the pooled scores
        (feature layout, scale, centroids and outlier thresholds per class; see :mod:`fpca.classify.trial`)
    phases : read-only mapping label -> PhaseKernels, the amplitude-phase kernels of the classes that have
        them (objective ``warp``); empty for sets of format 1 and 2
    """

    classes: Mapping[str, ClassKernels]
    posture_variance_ratio: FloatArray
    info: Mapping[str, Any] = field(default_factory=dict)
    classifier: Mapping[str, Any] = field(default_factory=dict)
    phases: Mapping[str, PhaseKernels] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "classes", MappingProxyType(dict(self.classes)))
        object.__setattr__(self, "phases", MappingProxyType(dict(self.phases)))
        unknown = sorted(set(self.phases) - set(self.classes))
        if unknown:
            raise InputError(f"phase kernels for unknown class(es) {unknown}", field="phases")
        object.__setattr__(self, "posture_variance_ratio", read_only(self.posture_variance_ratio, np.float64))
        object.__setattr__(self, "info", _frozen_json(dict(self.info)))
        object.__setattr__(self, "classifier", _frozen_json(dict(self.classifier)))

    @classmethod
    def from_estimator(cls, kernels: MotionKernels, info: Mapping[str, object] | None = None,
                       classifier: Mapping[str, Any] | None = None) -> KernelSet:
        kernels._check_fitted()
        classes = {POOLED: kernels.pooled_, **kernels.classes_}
        params = {"n_postures": kernels.pooled_.n_postures, "n_harmonics": kernels.n_harmonics,
                  "n_basis": kernels.basis_.n_basis, "order": kernels.basis_.order, "n_frames": kernels.n_frames_,
                  "lam": [float(x) for x in kernels.lams_]}
        ratio = np.asarray(kernels.postures_.all_variance_ratio_, dtype=np.float64)
        return cls(classes, ratio, {"parameters": params, **(info or {})}, classifier or {})

    def with_info(self, **info: object) -> KernelSet:
        """The same kernels (same digest) with more description."""
        return KernelSet(self.classes, self.posture_variance_ratio, {**_plain_json(self.info), **info},
                         self.classifier, self.phases)

    @property
    def default_objective(self) -> str:
        """The objective a request without one plans with: ``map``, the held-out winner (docs/results.md, "Timing:
        amplitude-phase kernels": the warp did not beat it, so sets with a phase part keep it too)."""
        return DEFAULT_OBJECTIVE

    @property
    def objectives(self) -> tuple[str, ...]:
        """The objectives this set can plan with (``warp`` needs a phase part)."""
        return ("map", "velocity", "mix", "warp") if self.phases else ("map", "velocity", "mix")

    @property
    def labels(self) -> tuple[str, ...]:
        """Class labels (without the pooled entry)."""
        return tuple(k for k in self.classes if k != POOLED)

    @property
    def dof_names(self) -> tuple[str, ...]:
        return next(iter(self.classes.values())).dof_names

    @property
    def units(self) -> tuple[str, ...]:
        return next(iter(self.classes.values())).units

    def __getitem__(self, label: str) -> ClassKernels:
        if label not in self.classes:
            raise InputError(f"unknown motion class {label!r}; known: {sorted(self.labels)}", field="class")
        return self.classes[label]

    # ---------------------------------------------------------------- serialisation
    def _class_headers(self) -> list[dict[str, Any]]:
        """What the digest covers besides the arrays, per class (no trial names)."""
        return [_kernel_header(label, f"c{i}_", ck) for i, (label, ck) in enumerate(self.classes.items())]

    def _phase_headers(self) -> list[dict[str, Any]]:
        return [{**_kernel_header(label, f"p{i}_", pk.amplitude), "landmarks": list(pk.phase.names),
                 "knots": list(pk.phase.knots), "via": pk.phase.via}
                for i, (label, pk) in enumerate(self.phases.items())]

    def _arrays(self) -> dict[str, np.ndarray]:
        arrays: dict[str, np.ndarray] = {"posture_variance_ratio": self.posture_variance_ratio}
        for i, ck in enumerate(self.classes.values()):
            arrays.update(_kernel_arrays(f"c{i}_", ck))
        for i, pk in enumerate(self.phases.values()):
            arrays.update({**_kernel_arrays(f"p{i}_", pk.amplitude), f"p{i}_landmark_times": pk.phase.times})
        return dict(sorted(arrays.items()))

    def _canonical_header(self) -> dict[str, Any]:
        header: dict[str, Any] = {"classes": self._class_headers(), "classifier": _plain_json(self.classifier)}
        if self.phases:  # absent when empty, so a set without phase part keeps its version-2 digest
            header["phases"] = self._phase_headers()
        return header

    def to_bytes(self) -> bytes:
        header = {"format": FORMAT, **self._canonical_header(), "info": _plain_json(self.info),
                  "trial_names": {label: list(ck.trial_names) for label, ck in self.classes.items()},
                  "phase_trial_names": {label: list(pk.amplitude.trial_names) for label, pk in self.phases.items()}}
        arrays = {**self._arrays(), "header": np.frombuffer(json.dumps(header, sort_keys=True).encode(),
                                                            dtype=np.uint8)}
        buf = io.BytesIO()
        np.savez(buf, **arrays)  # type: ignore[arg-type]  # numpy's stub fears a key "allow_pickle"; keys are names
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes, source: str = "<bytes>") -> KernelSet:
        """Read a kernel set; InputError (naming ``source``) for anything that is not a whole kernel set."""
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as npz:
                arrays = {name: npz[name] for name in npz.files}
            header = json.loads(bytes(arrays.pop("header")).decode())
        except (ValueError, KeyError, OSError, EOFError, json.JSONDecodeError, zipfile.BadZipFile,
                zlib.error) as exc:
            if "allow_pickle" in str(exc) and data[:4] == b"PK\x03\x04":  # an .npz holding an object array
                # (numpy also says allow_pickle of any non-.npz bytes: those are simply not a kernel set)
                raise InputError("refused: the file holds object arrays (Python pickles), which are never loaded; "
                                 "a kernel set holds numeric arrays only", source=source) from None
            if data[:4] != b"PK\x03\x04":  # not a zip archive at all (numpy's own advice would mislead)
                raise InputError("not a kernel set file: a kernel set is an .npz (zip) archive, and this file is "
                                 "not one", source=source) from None
            raise InputError(f"not a kernel set file, or a truncated one ({type(exc).__name__}: {exc})",
                             source=source) from None
        if not isinstance(header, dict) or header.get("format") not in READABLE_FORMATS:
            found = header.get("format") if isinstance(header, dict) else None
            raise InputError(f"unsupported kernel set format {found!r}; this version reads "
                             f"{', '.join(READABLE_FORMATS)}", source=source, field="format")
        try:
            return cls._from_parts(arrays, header)
        except (KeyError, IndexError, TypeError, ValueError) as exc:
            raise InputError(f"kernel set is incomplete or inconsistent: {type(exc).__name__} {exc}",
                             source=source) from None

    @classmethod
    def _from_parts(cls, arrays: Mapping[str, np.ndarray], header: Mapping[str, Any]) -> KernelSet:
        names = header.get("trial_names", {})
        classes = {c["label"]: _kernels_from(arrays, c, names) for c in header["classes"]}
        phase_names = header.get("phase_trial_names", {})
        phases = {c["label"]: PhaseKernels(_kernels_from(arrays, c, phase_names),
                                           PhaseModel(tuple(c["landmarks"]), tuple(c["knots"]), c["via"],
                                                      arrays[c["prefix"] + "landmark_times"]))
                  for c in header.get("phases", [])}
        return cls(classes, arrays["posture_variance_ratio"], header.get("info", {}), header.get("classifier", {}),
                   phases)

    @cached_property
    def digest(self) -> str:
        """SHA-256 of what the kernels compute with: every array (name, dtype, shape, values) and the
        canonical JSON of labels, basis, smoothing parameters, durations, DOF layout and the classifier.

        Computed over the content rather than the ``.npz`` bytes, whose zip entries carry timestamps.
        """
        h = hashlib.sha256()
        for name, arr in self._arrays().items():
            a = np.ascontiguousarray(arr)
            h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
            h.update(a.tobytes())
        h.update(json.dumps(self._canonical_header(), sort_keys=True, separators=(",", ":")).encode())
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
            raise DataNotFoundError(f"{path}: no kernel set here (run `fpca analyze --out DIR` first)")
        return cls.from_bytes(path.read_bytes(), source=str(path))

    def summary(self) -> dict[str, object]:
        """JSON-able description: classes, trial counts, eigenvalue shares, digest."""
        return {
            "format": FORMAT, "digest": self.digest, "info": _plain_json(self.info),
            "dof_names": list(self.dof_names), "units": list(self.units),
            "posture_variance_ratio": [float(x) for x in self.posture_variance_ratio],
            "classes": {label: {"n_trials": len(ck.trial_names), "n_postures": ck.n_postures,
                                "n_harmonics": ck.n_harmonics, "duration_s": ck.duration,
                                "explained_variance_ratio": [[float(x) for x in pk.explained_variance_ratio]
                                                             for pk in ck.posture_kernels]}
                        for label, ck in self.classes.items()},
            "phases": {label: {"landmarks": list(pk.phase.names),
                               "knots": [pk.phase.names[k] for k in pk.phase.knots],
                               "mean_landmark_times": [float(x) for x in pk.phase.mean]}
                       for label, pk in self.phases.items()},
        }


def _kernel_header(label: str, prefix: str, ck: ClassKernels) -> dict[str, Any]:
    return {"label": label, "prefix": prefix, "n_postures": ck.n_postures,
            "lams": [pk.lam for pk in ck.posture_kernels],
            "basis": {"n_basis": ck.basis.n_basis, "domain": list(ck.basis.domain), "order": ck.basis.order},
            "duration": ck.duration, "dof_names": list(ck.dof_names), "units": list(ck.units)}


def _kernel_arrays(prefix: str, ck: ClassKernels) -> dict[str, np.ndarray]:
    p = prefix
    arrays: dict[str, np.ndarray] = {p + "mean_posture": ck.mean_posture, p + "postures": ck.postures,
                                     p + "scores": ck.scores}
    for k, pk in enumerate(ck.posture_kernels):
        arrays.update({f"{p}k{k}_mean": pk.mean, f"{p}k{k}_harmonics": pk.harmonics,
                       f"{p}k{k}_eigenvalues": pk.eigenvalues, f"{p}k{k}_evr": pk.explained_variance_ratio})
    return arrays


def _kernels_from(arrays: Mapping[str, np.ndarray], c: Mapping[str, Any],
                  names: Mapping[str, Any]) -> ClassKernels:
    p, b = c["prefix"], c["basis"]
    kernels = tuple(
        PostureKernel(arrays[f"{p}k{k}_mean"], arrays[f"{p}k{k}_harmonics"], arrays[f"{p}k{k}_eigenvalues"],
                      arrays[f"{p}k{k}_evr"], float(c["lams"][k])) for k in range(c["n_postures"]))
    return ClassKernels(
        label=c["label"], basis=BSplineBasis(n_basis=b["n_basis"], domain=tuple(b["domain"]), order=b["order"]),
        mean_posture=arrays[p + "mean_posture"], postures=arrays[p + "postures"], posture_kernels=kernels,
        scores=arrays[p + "scores"], trial_names=tuple(c.get("trial_names", names.get(c["label"], ()))),
        duration=float(c["duration"]), dof_names=tuple(c["dof_names"]), units=tuple(c["units"]))
