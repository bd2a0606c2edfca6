"""A version without its recording says why: built with ``"report": false`` it never gets one (and the 404 says
so, naming the option), otherwise the report job attaches it later (and the 404 says where to look)."""

from __future__ import annotations

from pathlib import Path

import pytest

from fpca import MotionKernels, Preprocessor, load_bandai
from fpca.kernel_set import KernelSet
from service.core.errors import ServiceError
from service.core.service import build_service
from service.settings import Settings


def test_a_report_false_version_says_it_will_have_no_recording(tmp_path: Path, data_root: Path) -> None:
    trials = Preprocessor().fit_transform(load_bandai(data_root, styles=["normal"]).subset(range(10)))
    ks = KernelSet.from_estimator(MotionKernels(n_harmonics=8).fit(trials))
    svc = build_service(Settings(home=tmp_path, rerun_live="none"), jobs_enabled=False, live_enabled=False)
    try:
        svc.kernel_sets.create("quick", ks, {"options": {"report": False}})
        svc.kernel_sets.create("full", ks, {"options": {"report": True}})
        with pytest.raises(ServiceError) as quick:
            svc.kernel_sets.artifact("quick", 1, "analysis.rrd")
        assert quick.value.status == 404
        assert quick.value.body.message == ('quick@1 has no analysis.rrd: it was built with "report": false (build '
                                       'again without it for the analysis report and its recording)')
        with pytest.raises(ServiceError) as full:
            svc.kernel_sets.artifact("full", 1, "analysis.rrd")
        assert full.value.body.message.startswith("full@1 has no analysis.rrd yet: the analysis report and its "
                                                  "recording attach after the version")
    finally:
        svc.close()
