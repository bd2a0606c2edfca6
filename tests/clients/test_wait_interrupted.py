"""``FpcaClient.wait()`` on a job that ends ``interrupted``: the service is SIGKILLed while the client follows a
running build, and started again on the same port; ``wait()`` keeps looking while nothing answers and returns the
job as the restarted service reads it (``interrupted``), long before its own timeout. Before, the first look while
the service was down raised ``unavailable`` out of ``wait()``."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

from clients import FpcaApiError, FpcaClient
from service.schemas import JobOut
from tests.support.paths import PROJECT_ROOT
from tests.support.service_process import ServiceProcess, free_port, http_json, start, wait_until

NO_DEFAULT = {"FPCA_BUILD_DEFAULT": "false"}


def restart_on_the_same_port(svc: ServiceProcess) -> ServiceProcess:
    """``fpca serve`` again over the same store and HTTP port (new Zenoh and live ports), once it is ready."""
    env = {**svc.env, "FPCA_ZENOH_LISTEN": f"tcp/127.0.0.1:{free_port()}",
           "FPCA_RERUN_LIVE": f"127.0.0.1:{free_port()}"}
    log_path = svc.home / "serve-restarted.log"
    with open(log_path, "wb") as log:
        process = subprocess.Popen([sys.executable, "-m", "service.cli", "serve"], cwd=PROJECT_ROOT, env=env,
                                   stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                   start_new_session=True)
    again = ServiceProcess(base_url=svc.base_url, zenoh_endpoint=env["FPCA_ZENOH_LISTEN"], live_url="",
                           process=process, home=svc.home, log_path=log_path, env=env)
    try:
        wait_until(lambda: http_json(f"{svc.base_url}/v1/ready", timeout=2.0)[0] == 200, 120, interval=0.1,
                   message="the restarted service ready", process=process)
    except AssertionError:
        again.kill()
        raise AssertionError(again.log()[-3000:]) from None
    return again


def test_wait_returns_an_interrupted_job_across_a_restart(tmp_path: Path, data_root: Path) -> None:
    home = tmp_path / "home"
    svc = start(home, data_root, NO_DEFAULT)
    outcome: list[JobOut | BaseException] = []
    try:
        with FpcaClient(svc.base_url, timeout=30.0) as api:
            job = api.build("cut", "bandai-namco-2/raise-up-right-hand", report=False)
            wait_until(lambda: http_json(f"{svc.base_url}/v1/jobs/{job.id}")[1]["stage"] == "reading", 600,
                       interval=0.02, message="the build reading", process=svc.process)

            def follow() -> None:
                try:
                    outcome.append(api.wait(job.id, timeout=600))
                except BaseException as exc:  # noqa: BLE001 - reported below
                    outcome.append(exc)

            follower = threading.Thread(target=follow, daemon=True)
            follower.start()
            time.sleep(0.5)  # following the event stream
            svc.kill()
            time.sleep(1.0)  # nothing answers for a while
            assert not outcome, outcome
            svc = restart_on_the_same_port(svc)
            began = time.monotonic()
            follower.join(120)
            assert outcome, "wait() did not return within 120 s of the restart"
            result = outcome[0]
            assert not isinstance(result, FpcaApiError), f"wait() raised {result!r}"
            assert isinstance(result, JobOut), result
            assert result.state == "interrupted" and result.error is not None, result
            assert result.error.code == "interrupted"
            assert time.monotonic() - began < 60
    finally:
        svc.stop()
