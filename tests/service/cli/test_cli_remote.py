"""The CLI's remote commands against a live service: kernels list / show / pull, plan --remote (the same plan as
planning the pulled kernels locally), build from uploaded files, and store check on the store it leaves."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from clients import FpcaClient
from fpca.datasets.bandai import list_bandai
from fpca.kernel_set import KernelSet
from service.cli.remote import RemoteError, _pull
from tests.support.paths import PROJECT_ROOT
from tests.support.service_process import ServiceProcess


def fpca(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "service.cli", *args], capture_output=True, text=True, timeout=600,
                          cwd=PROJECT_ROOT, env=env)


def test_kernels_list_show_pull(served_kernel_set: ServiceProcess, tmp_path: Path) -> None:
    listed = fpca("kernels", "list", "--remote", served_kernel_set.base_url)
    assert listed.returncode == 0 and listed.stdout.startswith("default@1 "), listed.stderr
    shown = fpca("kernels", "show", "default@1", "--remote", served_kernel_set.base_url, "--json")
    digest = json.loads(shown.stdout)["digest"]
    pulled = fpca("kernels", "pull", "default", "--remote", served_kernel_set.base_url, "--out", str(tmp_path / "k"))
    assert pulled.returncode == 0, pulled.stderr
    assert KernelSet.load(tmp_path / "k").digest == digest
    missing = fpca("kernels", "show", "nope", "--remote", served_kernel_set.base_url)
    assert missing.returncode == 2 and "name: no kernel set named 'nope'" in missing.stderr and "404" in missing.stderr


def test_plan_remote_is_the_plan_of_the_pulled_kernels(served_kernel_set: ServiceProcess, tmp_path: Path) -> None:
    pulled = fpca("kernels", "pull", "default@1", "--remote", served_kernel_set.base_url, "--out", str(tmp_path / "k"))
    assert pulled.returncode == 0, pulled.stderr
    task = ["--class", "normal", "--n-frames", "75", "--frame-rate", "30", "--start", "0.07,-0.66,-1.19,0.37",
            "--via", "37:-1.28,-0.21,-1.17,1.99", "--end", "0.08,-0.62,-1.2,0.3", "--zero-velocity"]
    remote = fpca("plan", "default@1", "--remote", served_kernel_set.base_url, *task, "--json")
    local = fpca("plan", str(tmp_path / "k"), *task, "--json")
    assert remote.returncode == 0 and local.returncode == 0, remote.stderr + local.stderr
    assert json.loads(remote.stdout)["trajectory"] == json.loads(local.stdout)["trajectory"]
    bad = fpca("plan", "default", "--remote", served_kernel_set.base_url, "--class", "clumsy", *task[2:])
    assert bad.returncode == 2 and "class" in bad.stderr and "404" in bad.stderr


def test_build_from_files_then_store_check(served_kernel_set: ServiceProcess, data_root: Path) -> None:
    files = [str(f.path) for style in ("normal", "elderly") for f in list_bandai(data_root, styles=[style])[:6]]
    built = fpca("build", "cli", "--files", *files, "--remote", served_kernel_set.base_url, "--no-report")
    assert built.returncode == 0, built.stderr
    assert built.stdout.startswith("cli@1 "), built.stdout
    checked = fpca("store", "check", "--data-dir", str(served_kernel_set.home))
    assert checked.returncode == 0 and "0 problem(s)" in checked.stdout, checked.stdout + checked.stderr


def test_pull_refuses_kernels_whose_digest_is_not_the_one_the_service_states(served_kernel_set: ServiceProcess,
                                                                             tmp_path: Path) -> None:
    """A download that does not hash to the version's stated digest is an error and nothing is saved."""
    with FpcaClient(served_kernel_set.base_url) as real:
        stated = real.version("default@1")
        assert _pull(real, "default@1", tmp_path / "good") == 0  # the honest service: saved
        lying = SimpleNamespace(version=lambda ref: stated.model_copy(update={"digest": "0" * 64}),
                                download=real.download)
        with pytest.raises(RemoteError, match=r"^default@1: downloaded kernels have digest "
                                              rf"{stated.digest[:12]}, the service says 000000000000$"):
            _pull(lying, "default@1", tmp_path / "k")
    assert KernelSet.load(tmp_path / "good").digest == stated.digest and not (tmp_path / "k").exists()
