"""Classification: the motion class of one trial's frames against a stored version."""

from __future__ import annotations

import numpy as np

from fpca.classify.trial import classify_frames
from fpca.errors import FpcaError
from service.core.errors import Document, from_fpca_error, invalid, parse
from service.core.kernel_sets import KernelSets
from service.core.wire import DEG, ref_of
from service.schemas import ClassifyRequestIn, ClassifyResultOut


class Classifications:
    def __init__(self, kernel_sets: KernelSets) -> None:
        self.kernel_sets = kernel_sets

    def classify(self, name: str, version: str | int | None, body: Document | ClassifyRequestIn) -> ClassifyResultOut:
        """The nearest class of the request's frames (n_frames x n_dof, in the kernel set's DOF order)."""
        row = self.kernel_sets.resolve(name, version)
        request = parse(ClassifyRequestIn, body)
        ks = self.kernel_sets.kernel_set_of(row)
        n_dof = len(ks.dof_names)
        bad = next((i for i, f in enumerate(request.frames) if len(f) != n_dof), None)
        if bad is not None:
            raise invalid(f"frames[{bad}]: {len(request.frames[bad])} values for {n_dof} joints "
                          f"({', '.join(ks.dof_names)})", field=f"frames[{bad}]")
        frames = np.asarray(request.frames, dtype=np.float64) * (DEG if request.units == "deg" else 1.0)
        try:
            found = classify_frames(ks, frames)
        except FpcaError as exc:
            raise from_fpca_error(exc) from None
        return ClassifyResultOut(label=found.label, distances=found.distances, scores=found.scores.tolist(),
                                 outlier=found.outlier, kernel_set=ref_of(row))
