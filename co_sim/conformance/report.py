"""The whole check of one or more FMUs, and its table, failure lines and JSON report."""

from __future__ import annotations

import json
import math
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from co_sim.conformance.call_plan import CheckOptions, Job, plan
from co_sim.conformance.facts import unpack
from co_sim.conformance.judge import KINDS, OUTCOMES, CaseResult, finding_text
from co_sim.conformance.runner import run_job
from co_sim.conformance.states import CLASSES

_DEFAULT_OPTIONS = CheckOptions()  # the default of check_fmu and check_fmus (frozen)


# -- the whole check ------------------------------------------------------------------------------------------
@dataclass
class FmuReport:
    """Every case of one FMU, and what the table shows of them (``strict``: robustness fails too)."""

    path: str
    model_identifier: str
    cases: list[CaseResult]
    seconds: float
    notes: list[str] = field(default_factory=list)
    strict: bool = False

    def count(self, kind: str, hosts: bool = False) -> int:
        """The cases (of the hosts, or the others) with a finding of ``kind``."""
        return sum(
            1 for c in self.cases if (c.family == "hosts") == hosts and any(f["kind"] == kind for f in c.findings)
        )

    def count_class(self, cls: str) -> int:
        """The cases with a finding of class ``cls`` (violation, robustness, liberty), or ``not run``."""
        if cls == "not run":
            return sum(1 for c in self.cases if c.not_run)
        return sum(1 for c in self.cases if any(f["class"] == cls for f in c.findings))

    @property
    def passed(self) -> bool:
        """No violation (and, strict, no robustness finding)."""
        failing = ("violation", "robustness") if self.strict else ("violation",)
        return all(self.count_class(cls) == 0 for cls in failing)

    @property
    def memory_kb_per_cycle(self) -> float | None:
        for case in self.cases:
            rss = case.probes.get("rss_kb")
            if case.family == "memory" and rss and len(rss) > 2:
                warm = min(5, len(rss) - 2)  # growth after the first cycles (imports, caches)
                return (rss[-1] - rss[warm]) / (len(rss) - 1 - warm)
        return None

    @property
    def steps_again(self) -> str:
        probes = [c.probes["steps_again"] for c in self.cases if "steps_again" in c.probes]
        if not probes:
            return "n/a"
        if all(probes):
            return "yes"
        return "no" if not any(probes) else f"{sum(probes)}/{len(probes)}"

    def host_runs(self, host: str) -> tuple[int, int]:
        runs = [c for c in self.cases if c.family == "hosts" and c.probes.get("host") == host]
        return len(runs), sum(1 for c in runs if c.classification != "ok")


def check_fmu(
    fmu: str | Path,
    options: CheckOptions = _DEFAULT_OPTIONS,
    other: str | Path | None = None,
    progress: bool = True,
) -> FmuReport:
    """Run every check on ``fmu`` (``other``: an FMU whose serialized state it must refuse)."""
    from co_sim.simulation.progress import Progress

    began = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="dmpcosim_check_") as tmp:
        facts = unpack(fmu, Path(tmp) / "fmu")
        other_facts = None
        if other is not None:
            other_facts = unpack(other, Path(tmp) / "other")
            same = other_facts.guid == facts.guid or other_facts.standard != facts.standard
            if not other_facts.can_serialize or same:
                other_facts = None
        binaries = {"self": str(facts.binary)}
        if other_facts is not None:
            binaries["other"] = str(other_facts.binary)
        jobs = plan(facts, options, other_facts)
        bar = Progress(len(jobs), f"check-fmu {facts.model_identifier}", enabled=progress)
        done = [0]
        lock = threading.Lock()

        def run(job: Job) -> list[CaseResult]:
            results = run_job(job, facts, binaries, options.timeout, options.memory_mb)
            with lock:
                done[0] += 1
                bar.update(done[0])
            return results

        with ThreadPoolExecutor(max_workers=max(options.workers, 1)) as pool:
            cases = [case for results in pool.map(run, jobs) for case in results]
        bar.close()
    notes = []
    if facts.can_serialize and other_facts is None:
        notes.append("no other FMU that serializes its state: the different-FMU deSerialize case did not run")
    if not facts.has_resources:
        notes.append("no resources folder: instantiation with a missing resource location was not checked")
    if facts.only_one_instance:
        notes.append("canBeInstantiatedOnlyOncePerProcess: the cases with two instances did not run")
    if options.hosts and facts.standard == 3:
        notes.append("FMI 3.0: the host runs are Ecos's only (libcosim does not load FMI 3.0 FMUs: its issue 741)")
    return FmuReport(str(fmu), facts.model_identifier, cases, time.monotonic() - began, notes, options.strict)


def check_fmus(
    paths: list[str | Path], options: CheckOptions = _DEFAULT_OPTIONS, progress: bool = True
) -> list[FmuReport]:
    """:func:`check_fmu` on each FMU, each with the next one as the 'different FMU'."""
    paths = [Path(p) for p in paths]
    for p in paths:
        if not p.is_file():
            raise ValueError(f"FMU not found: {p}")
    reports = []
    for k, path in enumerate(paths):
        other = paths[(k + 1) % len(paths)] if len(paths) > 1 else None
        reports.append(check_fmu(path, options, other, progress))
    return reports


# -- the table and the JSON -----------------------------------------------------------------------------------
_COLUMNS = (
    ("crash", "crashes"),
    ("hang", "hangs"),
    ("abnormal exit", "abn. exits"),
    ("silent NaN", "silent NaN"),
    ("illegal OK", "illegal OK"),
    ("bad status", "bad status"),
    ("bad value accepted", "bad value acc."),
    ("mismatch", "mismatches"),
)
_CLASS_COLUMNS = (("violation", "violations"), ("robustness", "robustness"), ("liberty", "liberties"))


def format_table(reports: list[FmuReport], hosts: bool = False) -> str:
    """One row per FMU: cases, the cases of each class, not run, of each kind, memory growth, steps again,
    (hosts), verdict (FAIL on a violation; strict, on a robustness finding too)."""
    header = ["FMU", "cases"] + [label for _, label in _CLASS_COLUMNS] + ["not run"]
    header += [label for _, label in _COLUMNS] + ["kB/cycle", "steps again"]
    if hosts:
        header += ["Ecos runs", "Ecos abn.", "libcosim runs", "libcosim abn."]
    header.append("verdict")
    rows = []
    for r in reports:
        memory = r.memory_kb_per_cycle
        row = [r.model_identifier, str(len(r.cases))] + [str(r.count_class(c)) for c, _ in _CLASS_COLUMNS]
        row += [str(r.count_class("not run"))] + [str(r.count(c)) for c, _ in _COLUMNS]
        row += ["n/a" if memory is None else f"{memory:.1f}", r.steps_again]
        if hosts:
            for host in ("Ecos", "libcosim"):
                row += [str(n) for n in r.host_runs(host)]
        row.append("PASS" if r.passed else "FAIL")
        rows.append(row)
    widths = [max(len(x) for x in column) for column in zip(header, *rows)]
    lines = [
        "  ".join(x.ljust(w) if i == 0 else x.rjust(w) for i, (x, w) in enumerate(zip(line, widths)))
        for line in [header, *rows]
    ]
    return "\n".join([lines[0], "  ".join("-" * w for w in widths), *lines[1:]])


def format_failures(reports: list[FmuReport], limit: int = 40) -> str:
    """The cases that are not ok, worst first, one line each with the finding that makes their outcome
    (fuzz cases with their seed and index), at most ``limit`` per FMU."""
    lines = []
    for r in reports:
        cases = sorted((c for c in r.cases if c.outcome != "ok"), key=lambda c: OUTCOMES.index(c.outcome))
        for c in cases[:limit]:
            where = f" [seed {c.seed}, index {c.index}]" if c.index is not None else ""
            if c.outcome == "not run":
                text = c.not_run
            else:
                text = finding_text(next(f for f in c.findings if f["class"] == c.outcome))
                kind = next(f["kind"] for f in c.findings if f["class"] == c.outcome)
                text = f"{kind}: {text}"
            again = " (replayed in a fresh process)" if c.replayed else ""
            lines.append(f"{r.model_identifier}: {c.outcome}: {c.family}: {c.description}{where}{again}: {text}")
        if len(cases) > limit:
            more = len(cases) - limit
            lines.append(f"{r.model_identifier}: ... and {more} more cases that are not ok (see the JSON)")
    return "\n".join(lines)


def _trimmed(case: CaseResult) -> tuple[list, list]:
    """The last calls and log messages a report keeps: 12 of a failing case, 3 of a passing one."""
    keep = 12 if case.outcome != "ok" else 3
    return case.calls[-keep:], case.log[-keep:]


def _plain(value):
    """JSON without NaN/Infinity: non-finite floats as strings."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def report_json(reports: list[FmuReport], options: CheckOptions) -> dict:
    """Every case of every FMU, with its outcome, findings (each with its kind, class, detail and rule),
    last calls and log messages; the summary counts the cases of each class and of each kind."""
    fmus = []
    for r in reports:
        summary = {c: r.count_class(c) for c in (*CLASSES, "not run")}
        summary.update({k: r.count(k) for k in KINDS})
        summary.update(
            cases=len(r.cases),
            memory_kb_per_cycle=r.memory_kb_per_cycle,
            steps_again=r.steps_again,
            passed=r.passed,
            strict=r.strict,
            seconds=round(r.seconds, 1),
        )
        if options.hosts:
            summary["hosts"] = {h: dict(zip(("runs", "abnormal_exits"), r.host_runs(h))) for h in ("Ecos", "libcosim")}
        cases = []
        for c in r.cases:
            case = {"family": c.family, "description": c.description, "outcome": c.outcome}
            case["classification"] = c.classification
            if c.index is not None:
                case.update(seed=c.seed, index=c.index)
            if c.not_run:
                case.update(not_run=c.not_run)
            if c.replayed:
                case.update(replayed=True)
            calls, log = _trimmed(c)
            case.update(findings=c.findings, last_calls=calls, log=log)
            if c.returncode:
                case.update(returncode=c.returncode, stderr=c.stderr)
            cases.append(case)
        fmus.append(
            {
                "path": r.path,
                "model_identifier": r.model_identifier,
                "summary": summary,
                "notes": r.notes,
                "cases": cases,
            }
        )
    options_dict = {k: getattr(options, k) for k in CheckOptions.__dataclass_fields__}
    return _plain({"options": options_dict, "passed": all(r.passed for r in reports), "fmus": fmus})


def write_json(reports: list[FmuReport], options: CheckOptions, path: str | Path) -> Path:
    """:func:`report_json` to ``path`` (written whole, then renamed into place)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    partial.write_text(json.dumps(report_json(reports, options), indent=1))
    partial.replace(path)
    return path
