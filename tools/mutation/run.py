"""Mutation testing of the core (``make mutation``): a seeded sample of cosmic-ray's mutants per module, each
mutant running only its file's tests (``targets.toml``), in a scratch copy of the tree so the work tree is
never touched. Prints the score per module and every surviving mutant; ``--report`` writes the Markdown
report (``docs/MUTATION.md``) with the equivalent survivors (``equivalent.toml``) and why each is equivalent.

Score = killed / (mutants run - equivalent survivors). A mutant whose tests time out counts as killed (the
tests noticed); one the module cannot even import is killed too (a test run fails).

    python tools/mutation/run.py                      # every module of targets.toml
    python tools/mutation/run.py --modules planning   # one module
    python tools/mutation/run.py --rerun-survivors    # re-test only the last run's survivors (after new tests)
    python tools/mutation/run.py --report-only --report docs/MUTATION.md
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import shutil
import subprocess
import sys
import time
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, TypedDict

from cosmic_ray.commands.init import init
from cosmic_ray.mutating import mutate_and_test
from cosmic_ray.work_db import WorkDB, use_db
from cosmic_ray.work_item import TestOutcome, WorkerOutcome, WorkItem, WorkResult

ROOT = Path(__file__).resolve().parents[2]
KILLED = {"killed", "timeout", "error"}
HERE = Path(__file__).resolve().parent
OUT = ROOT / "out" / "mutation"


class Settings(TypedDict):
    """The ``[settings]`` table of targets.toml."""

    seed: int
    sample_per_module: int
    samples: dict[str, int]
    timeout_factor: float
    timeout_slack_s: float
    exclude_operators: list[str]


@dataclass
class Mutant:
    file: str
    line: int
    definition: str
    operator: str
    occurrence: int
    outcome: str  # killed | survived | timeout | no-test | error | removed (a survivor whose code was deleted)
    diff: str
    seconds: float
    equivalent: str = ""  # the reason, when listed in equivalent.toml


def scratch_copy(name: str = "tree") -> Path:
    """The tracked and untracked-but-not-ignored files of the work tree, copied to out/mutation/{name}."""
    tree = OUT / name
    shutil.rmtree(tree, ignore_errors=True)
    listed = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, check=True,
                            capture_output=True).stdout.decode().split("\0")
    for name in filter(None, listed):
        src = ROOT / name
        if src.is_file():
            (tree / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, tree / name)
    return tree


def test_command(tests: list[str]) -> str:
    return f"{sys.executable} -m pytest -x -q -p no:cacheprovider {' '.join(tests)}"


def baseline_seconds(tests: list[str]) -> float:
    """Run the unmutated tests once (also compiles numba's cache); they must pass."""
    t0 = time.perf_counter()
    done = subprocess.run(test_command(tests).split(), capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"the unmutated tests fail: {' '.join(tests)}\n{done.stdout[-3000:]}")
    return time.perf_counter() - t0


def enumerate_mutants(module: str, files: list[str], exclude: list[re.Pattern[str]]) -> list[WorkItem]:
    db_path = OUT / f"{module}.sqlite"
    db_path.unlink(missing_ok=True)
    with use_db(str(db_path), WorkDB.Mode.create) as db:
        init([Path(f) for f in files], db, {})
        items = [w for w in db.pending_work_items
                 if not any(p.search(w.mutations[0].operator_name) for p in exclude)]
    return sorted(items, key=lambda w: (str(w.mutations[0].module_path), w.mutations[0].operator_name,
                                        w.mutations[0].occurrence))


def outcome_of(result: WorkResult) -> str:
    if result.worker_outcome == WorkerOutcome.NO_TEST:
        return "no-test"
    if result.worker_outcome != WorkerOutcome.NORMAL:
        return "error"
    if result.test_outcome == TestOutcome.SURVIVED:
        return "survived"
    return "timeout" if result.output == "timeout" else "killed"


def load_equivalents() -> list[dict[str, object]]:
    path = HERE / "equivalent.toml"
    return tomllib.loads(path.read_text()).get("equivalent", []) if path.exists() else []


def equivalent_reason(m: Mutant, equivalents: list[dict[str, object]]) -> str:
    for e in equivalents:
        if (e["file"], e["operator"], e["occurrence"]) == (m.file, m.operator, m.occurrence) and \
                str(e.get("diff_contains", "")) in m.diff:
            return str(e["reason"])
    return ""


def run_module(module: str, targets: dict[str, list[str]], settings: Settings, args: argparse.Namespace,
               equivalents: list[dict[str, object]]) -> list[Mutant]:
    exclude = [re.compile(p) for p in settings["exclude_operators"]]
    previous = {(m["file"], m["operator"], m["occurrence"]): Mutant(**m) for m in load_results(module)}
    items = enumerate_mutants(module, list(targets), exclude)
    if args.rerun_survivors:
        survivors = [m for m in previous.values() if m.outcome == "survived"]
        chosen = [w for w in items if same_mutant(w, items, survivors) is not None]
        print(f"[{module}] re-testing {len(chosen)} of the last run's {len(survivors)} survivors (the others are "
              "gone from the sources)", flush=True)
    else:
        n = args.sample or settings.get("samples", {}).get(module, settings["sample_per_module"])
        chosen = random.Random(f"{settings['seed']}:{module}").sample(items, min(n, len(items)))
        chosen.sort(key=lambda w: (str(w.mutations[0].module_path), w.mutations[0].start_pos))
        print(f"[{module}] {len(chosen)} of {len(items)} mutants over {len(targets)} files", flush=True)
    baselines: dict[tuple[str, ...], float] = {}
    failing: dict[tuple[str, ...], RuntimeError] = {}

    def budget(f: str) -> float:
        """The timeout of a mutant of ``f``: from one unmutated run of its tests, made when first needed (so a
        module's time budget, which it counts in, is not spent on the tests of files whose mutants never run)."""
        tests = tuple(targets[f])
        if tests in failing:
            raise failing[tests]
        if tests not in baselines:
            try:
                baselines[tests] = baseline_seconds(list(tests))
            except RuntimeError as exc:
                failing[tests] = exc
                raise
        return settings["timeout_factor"] * baselines[tests] + settings["timeout_slack_s"]

    results = {k: v for k, v in previous.items()} if args.rerun_survivors else {}
    if args.rerun_survivors:  # a survivor whose key moved is replaced by its re-test under the new key
        matched = []
        for w in chosen:
            old = same_mutant(w, items, [m for m in previous.values() if m.outcome == "survived"])
            if old is not None:
                matched.append(old)
                results.pop((old.file, old.operator, old.occurrence), None)
        for key, m in list(results.items()):  # a survivor no current mutant is: its code was deleted
            if m.outcome == "survived" and m not in matched:
                results[key] = Mutant(**{**asdict(m), "outcome": "removed"})
    moved = moved_mutants(list(previous.values()))
    deadline = time.monotonic() + args.max_minutes * 60
    for i, w in enumerate(chosen):
        if time.monotonic() > deadline:
            print(f"[{module}] time budget spent: {len(chosen) - i} mutants not run", flush=True)
            break
        spec = w.mutations[0]
        known = previous.get(key_of(w))
        if known is not None and known.line != spec.start_pos[0]:
            known = None  # the sources moved: that key is another mutant now
        site = site_of(w, items) if known is None else None
        known = known or (moved.get(site) if site is not None else None)
        if args.keep_killed and known is not None and known.outcome in KILLED:
            # killed before (at the same line, or the same mutation of the same text that moved), by tests that
            # have only grown since
            known = Mutant(**{**asdict(known), "line": spec.start_pos[0], "occurrence": spec.occurrence})
            results[key_of(w)] = known
            print(f"[{module}] {i + 1}/{len(chosen)} {known.outcome:8s} {known.file}:{known.line} {known.operator} "
                  "(kept from the last run)", flush=True)
            continue
        t0 = time.perf_counter()
        try:
            timeout = budget(str(spec.module_path))
        except RuntimeError as exc:  # this file's tests fail unmutated: its mutants cannot be judged
            print(f"[{module}] {i + 1}/{len(chosen)} not run: {exc}", flush=True)
            continue
        result = mutate_and_test(w.mutations, test_command(targets[str(spec.module_path)]), timeout)
        m = Mutant(file=str(spec.module_path), line=spec.start_pos[0], definition=spec.definition_name or "",
                   operator=spec.operator_name, occurrence=spec.occurrence, outcome=outcome_of(result),
                   diff=result.diff or "", seconds=round(time.perf_counter() - t0, 1))
        m.equivalent = equivalent_reason(m, equivalents) if m.outcome == "survived" else ""
        results[key_of(w)] = m
        print(f"[{module}] {i + 1}/{len(chosen)} {m.outcome:8s} {m.file}:{m.line} {m.operator} "
              f"({m.seconds:.0f} s)", flush=True)
    ordered = sorted(results.values(), key=lambda m: (m.file, m.line, m.operator, m.occurrence))
    (OUT / f"{module}.json").write_text(json.dumps([asdict(m) for m in ordered], indent=1))
    return ordered


Site = tuple[str, str, str]  # file, operator, the text of the line it mutates


def removed_line(diff: str) -> str:
    """The source line a mutant's diff replaces (stripped)."""
    return next((line[1:].strip() for line in diff.splitlines() if line.startswith("-") and
                 not line.startswith("---")), "")


def moved_mutants(previous: list[Mutant]) -> dict[Site, Mutant]:
    """The last run's mutants by site (what they change, not where), for the sites that had one mutant: a mutant
    found at another line now is the same mutation of the same text when its site is one of these and is unique
    in the current source too (:func:`site_of`)."""
    counts: dict[Site, int] = {}
    by_site: dict[Site, Mutant] = {}
    for m in previous:
        site = (m.file, m.operator, removed_line(m.diff))
        counts[site] = counts.get(site, 0) + 1
        by_site[site] = m
    return {site: m for site, m in by_site.items() if counts[site] == 1}


def site_of(w: WorkItem, items: list[WorkItem]) -> Site | None:
    """A work item's site, from the current source; None when its line has more than one mutant of its operator
    or its text is on more than one line of the file (then "the same mutation" is ambiguous)."""
    spec = w.mutations[0]
    path = str(spec.module_path)
    lines = [line.strip() for line in Path(path).read_text().splitlines()]
    text = lines[spec.start_pos[0] - 1]
    same_line = sum(1 for o in items if str(o.mutations[0].module_path) == path and o.mutations[0].operator_name ==
                    spec.operator_name and o.mutations[0].start_pos[0] == spec.start_pos[0])
    return (path, spec.operator_name, text) if same_line == 1 and lines.count(text) == 1 else None


def same_mutant(w: WorkItem, items: list[WorkItem], previous: list[Mutant]) -> Mutant | None:
    """The mutant of ``previous`` that ``w`` is: the same key at the same line, else the same site (its line
    moved, :func:`moved_mutants`)."""
    spec = w.mutations[0]
    for m in previous:
        if (m.file, m.operator, m.occurrence, m.line) == (str(spec.module_path), spec.operator_name,
                                                          spec.occurrence, spec.start_pos[0]):
            return m
    site = site_of(w, items)
    return moved_mutants(previous).get(site) if site is not None else None


def key_of(w: WorkItem) -> tuple[str, str, int]:
    s = w.mutations[0]
    return str(s.module_path), s.operator_name, s.occurrence


def load_results(module: str) -> list[dict[str, Any]]:
    path = OUT / f"{module}.json"
    return json.loads(path.read_text()) if path.exists() else []


def score(mutants: list[Mutant]) -> tuple[int, int, int, int, float]:
    """(run, killed, equivalent, surviving non-equivalent, score in %)."""
    run = [m for m in mutants if m.outcome not in ("no-test", "removed")]  # removed: its code was deleted
    killed = sum(m.outcome in KILLED for m in run)
    equivalent = sum(m.outcome == "survived" and bool(m.equivalent) for m in run)
    survived = sum(m.outcome == "survived" and not m.equivalent for m in run)
    denominator = len(run) - equivalent
    return len(run), killed, equivalent, survived, 100.0 * killed / denominator if denominator else 100.0


def summary(all_results: dict[str, list[Mutant]]) -> str:
    lines = ["| module | mutants run | killed | equivalent | surviving | score (non-equivalent) |",
             "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for module, mutants in all_results.items():
        run, killed, equivalent, survived, pct = score(mutants)
        lines.append(f"| {module} | {run} | {killed} | {equivalent} | {survived} | {pct:.1f} % |")
    return "\n".join(lines)


def survivors_text(all_results: dict[str, list[Mutant]], equivalent: bool) -> str:
    out = []
    for module, mutants in all_results.items():
        for m in mutants:
            if m.outcome == "survived" and bool(m.equivalent) == equivalent:
                diff = "\n".join(line for line in m.diff.splitlines() if line.startswith(("+", "-"))
                                 and not line.startswith(("+++", "---")))
                out.append(f"- **{module}** `{m.file}:{m.line}` in `{m.definition}`, {m.operator} #{m.occurrence}"
                           + (f": {m.equivalent}" if equivalent else "") + f"\n\n```diff\n{diff}\n```")
    return "\n".join(out) or "(none)"


def write_report(path: Path, all_results: dict[str, list[Mutant]], settings: Settings) -> None:
    text = f"""# Mutation testing of the core

`make mutation` (`tools/mutation/run.py`, cosmic-ray {_version()}): a seeded random sample of the mutants of
each module (seed {settings['seed']}; the count run is in the table), each mutant running only its file's
tests (`tools/mutation/targets.toml`) with `pytest -x`, timeout {settings['timeout_factor']} x the unmutated run
+ {settings['timeout_slack_s']} s. Bit-operator replacements are left out (on floats they only raise TypeError).
Score = killed / (mutants run - equivalent survivors); a timeout counts as killed. Not part of CI.

## Score per module

{summary(all_results)}

## Surviving mutants (not equivalent)

{survivors_text(all_results, equivalent=False)}

## Equivalent survivors (listed in `tools/mutation/equivalent.toml`, with the reason)

{survivors_text(all_results, equivalent=True)}
"""
    path.write_text(text)


def _version() -> str:
    from importlib.metadata import version

    return version("cosmic-ray")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modules", nargs="*", help="modules of targets.toml (default: all)")
    parser.add_argument("--sample", type=int, help="mutants per module (default: targets.toml)")
    parser.add_argument("--max-minutes", type=float, default=30.0, help="time budget per module")
    parser.add_argument("--rerun-survivors", action="store_true")
    parser.add_argument("--keep-killed", action="store_true",
                        help="reuse the last run's killed mutants at unchanged lines (a larger sample grows on it)")
    parser.add_argument("--tree", default="tree", help="scratch copy under out/mutation (one per parallel run)")
    parser.add_argument("--report-only", action="store_true", help="only rewrite the report from the last results")
    parser.add_argument("--report", type=Path, help="write the Markdown report here (e.g. docs/MUTATION.md)")
    parser.add_argument("--targets", type=Path, default=HERE / "targets.toml",
                        help="the targets file (e.g. a copy without tests not written yet: a first pass)")
    args = parser.parse_args()
    config = tomllib.loads(args.targets.read_text())
    settings: Settings = config["settings"]
    modules: dict[str, dict[str, list[str]]] = config["modules"]
    chosen = args.modules or list(modules)
    unknown = sorted(set(chosen) - set(modules))
    if unknown:
        sys.exit(f"unknown module(s) {unknown}; known: {sorted(modules)}")
    OUT.mkdir(parents=True, exist_ok=True)
    equivalents = load_equivalents()
    all_results: dict[str, list[Mutant]] = {}
    if not args.report_only:
        tree = scratch_copy(args.tree)
        here = Path.cwd()
        os.chdir(tree)
        try:
            for module in chosen:
                try:
                    all_results[module] = run_module(module, modules[module], settings, args, equivalents)
                except RuntimeError as exc:  # this module's tests fail unmutated: nothing to measure
                    print(f"[{module}] not run: {exc}", flush=True)
        finally:
            os.chdir(here)
    for module in modules:  # the report covers every module with results, run now or before
        if module not in all_results and load_results(module):
            all_results[module] = [Mutant(**m) for m in load_results(module)]
            for m in all_results[module]:
                m.equivalent = equivalent_reason(m, equivalents) if m.outcome == "survived" else ""
    print(summary(all_results))
    print("\nSurviving mutants:\n" + survivors_text(all_results, equivalent=False))
    if args.report:
        write_report(args.report if args.report.is_absolute() else ROOT / args.report, all_results, settings)


if __name__ == "__main__":
    main()
