"""Sampled plans from the clients: a plan request asking for ``samples`` (see :class:`service.schemas.SamplesIn`)."""

from __future__ import annotations

from typing import Any

from service.schemas import PlanRequestIn, SamplesIn


def asking_samples(request: PlanRequestIn | dict[str, Any], samples: int | None, seed: int = 0
                   ) -> PlanRequestIn | dict[str, Any]:
    """``request`` asking for ``samples`` sampled plans drawn with ``seed`` (``samples`` None: as given). A model
    gets a validated ``SamplesIn`` (a pydantic ValidationError for n outside 1..100 or a negative seed); a dict
    gets the wire's ``{"n": samples, "seed": seed}`` (the service validates it: 422 naming ``samples.n``)."""
    if samples is None:
        return request
    if isinstance(request, PlanRequestIn):
        return request.model_copy(update={"samples": SamplesIn(n=samples, seed=seed)})
    return {**request, "samples": {"n": samples, "seed": seed}}
