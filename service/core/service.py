"""The composition root: :func:`build_service` makes every collaborator of one service process once, from its
settings, and passes each to the use cases that need it. Adapters (HTTP, Zenoh, the CLI) get the
:class:`Service` and call its use cases; nothing is attached afterwards."""

from __future__ import annotations

import logging
from dataclasses import dataclass

from fpca.cache import set_process_budget
from service.core.builds import Builds
from service.core.classifications import Classifications
from service.core.datasets import Datasets
from service.core.events import Events
from service.core.ingest import Recorder
from service.core.jobs import JobManager
from service.core.kernel_sets import KernelSets
from service.core.lane import ComputeLane
from service.core.models import Models
from service.core.plan_recordings import PlanRecordings
from service.core.plan_worker import PlanWorker
from service.core.plans import ObservePlan, PlanBudget, Plans
from service.core.status import ServiceStatus
from service.live import LiveRecording, open_live
from service.settings import Settings
from service.store import Store

log = logging.getLogger("fpca.service")


@dataclass(frozen=True)
class Service:
    """One service process: its store and the use cases over it."""

    settings: Settings
    store: Store
    events: Events
    status: ServiceStatus
    lane: ComputeLane  # plans of every transport, in arrival order (costly ones: the plan worker)
    classify_lane: ComputeLane  # classifications: a 50,000-frame trial (0.65 s) must not hold the plans' lane
    kernel_sets: KernelSets
    plans: Plans
    classifications: Classifications
    datasets: Datasets
    builds: Builds
    ingest: Recorder
    live: LiveRecording | None  # the live Rerun stream (None when off or its port is taken)
    jobs: JobManager | None  # None in a process without build workers

    def close(self) -> None:
        """Stop the workers, the live stream and the lane (queued computations finish), then the store."""
        if self.jobs is not None:
            self.jobs.close()
        if self.live is not None:
            self.live.close()
        self.lane.close()
        self.classify_lane.close()
        self.plans.close()
        self.store.close()


def build_service(settings: Settings, *, jobs_enabled: bool = True, live_enabled: bool = True,
                  observe_plan: ObservePlan | None = None) -> Service:
    """Open the store (checked: problems are logged and reported by readiness), the live stream, the build
    workers (jobs a previous run left active read ``interrupted``), and wire the use cases over them."""
    store = Store(settings.home)
    status = ServiceStatus(store_problems=store.check())
    for problem in status.store_problems:
        log.error("store check: %s", problem)
    events = Events()
    kernel_sets = KernelSets(store, Models(), events)
    live = open_live(settings.rerun_live) if live_enabled else None
    classifications = Classifications(kernel_sets)
    ingest = Recorder(settings, store, kernel_sets, classifications, live)
    jobs = JobManager(store, kernel_sets, events) if jobs_enabled else None
    if jobs is not None:
        interrupted = jobs.start()
        if interrupted:
            log.warning("%d job(s) of a previous run were interrupted", interrupted)
    lane = ComputeLane()
    # half of the cache budget in this process, half in the costly-plan worker's (service.core.plan_worker)
    set_process_budget(settings.cache_bytes // 2)
    plans = Plans(kernel_sets, lane, record=PlanRecordings(store, live), observe=observe_plan,
                  budget=PlanBudget(settings.max_plan_cost, settings.cache_bytes),
                  worker=PlanWorker(settings.cache_bytes // 2, settings.plan_deadline_s))
    return Service(settings=settings, store=store, events=events, status=status, lane=lane,
                   classify_lane=ComputeLane(), kernel_sets=kernel_sets,
                   plans=plans,
                   classifications=classifications, datasets=Datasets(settings, store),
                   builds=Builds(settings, store, jobs, ingest), ingest=ingest, live=live, jobs=jobs)
