"""Running the cases: each job in child processes (the case runner, or a host), watched for a timeout."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from co_sim.conformance.call_plan import Job
from co_sim.conformance.facts import Facts
from co_sim.conformance.judge import CaseResult, _fmi, judge_segment

RUNNER = Path(__file__).with_name("case.py")


# -- running the cases ----------------------------------------------------------------------------------------
@dataclass
class ChildOutcome:
    """What one child process left: its JSON records, exit code (negative: signal), whether it timed out."""

    records: list[dict]
    returncode: int | None
    timed_out: bool
    stderr: str
    seconds: float


def child_env() -> dict[str, str]:
    """The environment of a case process: one thread for the numeric libraries."""
    env = dict(os.environ)
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
        env[name] = "1"
    return env


def run_child(command: list[str], payload: str | None, timeout: float) -> ChildOutcome:
    """Run ``command``, ``payload`` on its stdin; kill its process group once a case (from one
    ``begin`` record to the next, or to the process's end) takes longer than ``timeout``."""
    start = time.monotonic()
    process = subprocess.Popen(
        command,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=child_env(),
        start_new_session=True,
    )
    records: list[dict] = []
    mark = [start]
    err: list[bytes] = []

    def read_stdout() -> None:
        for line in process.stdout:
            try:
                record = json.loads(line)
            except ValueError:
                continue
            if "begin" in record or "done" in record:
                mark[0] = time.monotonic()
            records.append(record)

    def read_stderr() -> None:
        err.append(process.stderr.read())

    readers = [threading.Thread(target=read_stdout, daemon=True), threading.Thread(target=read_stderr, daemon=True)]
    for reader in readers:
        reader.start()
    try:
        process.stdin.write((payload or "").encode())
        process.stdin.close()
    except OSError:
        pass
    timed_out = False
    try:
        while process.poll() is None:
            if time.monotonic() - mark[0] > timeout:
                timed_out = True
                break
            time.sleep(0.02)
    finally:  # a timeout, or the parent interrupted: end the case's process group
        if process.poll() is None:
            try:
                os.killpg(process.pid, 9)
            except OSError:
                pass
            process.wait()
    for reader in readers:
        reader.join(timeout=5)
    stderr = b"".join(err).decode(errors="replace")[-3000:]
    return ChildOutcome(records, process.returncode, timed_out, stderr, time.monotonic() - start)


def _died(result: CaseResult, outcome: ChildOutcome, timeout: float, standard: int = 2) -> None:
    last = _fmi(result.calls[-1]["op"], standard) if result.calls else "the case's start (before its first call)"
    if outcome.timed_out:
        result.add_failure("hang", f"no end after {timeout:g} s (last call: {last})")
    else:
        result.add_failure("crash", f"{_exit_text(outcome.returncode)} in {last}")
    result.returncode, result.stderr = outcome.returncode, outcome.stderr[-1500:]


def _exit_text(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


@dataclass
class _Process:
    """What one case process left, sorted by segment."""

    by_segment: dict[int, list[dict]]
    ended: set[int]
    done: bool
    stopped: int | None  # the segment after which it stopped (an fmi2Fatal)
    load_error: str | None


def _sorted(outcome: ChildOutcome) -> _Process:
    process = _Process({}, set(), False, None, None)
    for rec in outcome.records:
        if "load_error" in rec:
            process.load_error = rec["load_error"]
        elif rec.get("done"):
            process.done = True
        elif "stopped" in rec:
            process.stopped = rec["stopped"]
        elif "seg" in rec:
            process.by_segment.setdefault(rec["seg"], []).append(rec)
            if rec.get("end"):
                process.ended.add(rec["seg"])
    return process


def run_job(
    job: Job, facts: Facts, binaries: dict[str, str], timeout: float, memory_mb: int = 4096
) -> list[CaseResult]:
    """Run a job's segments; one result per segment, and one for the exit of a grouped job's last process.

    A crash or hang ends the process: the next segment starts a fresh one; so does an fmi2Fatal (after
    the segment it happened in). The exit of every process is judged (abnormal exit): with the segment
    it stopped after, or with the job's last case. A segment that could not run all its calls after it
    had shared its process with others runs again, alone, in a fresh process (``replayed``)."""
    if job.host is not None:
        return [_run_host(job, timeout)]
    n = len(job.segments)
    results: list[CaseResult] = []
    first: set[int] = set()  # the segments that ran first in their process
    start = 0
    payload = {
        "binaries": binaries,
        "segments": [s.ops for s in job.segments],
        "memory_mb": memory_mb,
        "standard": facts.standard,
    }
    command = [sys.executable, "-I", str(RUNNER)]
    while start < n:
        outcome = run_child(command, json.dumps({**payload, "start": start}), timeout)
        process = _sorted(outcome)
        if process.load_error is not None:
            for segment in job.segments[start:]:
                result = CaseResult(segment.family, segment.description, seed=segment.seed, index=segment.index)
                result.add("setup failed", "violation", f"the binary does not load: {process.load_error}")
                results.append(result)
            return results
        first.add(start)
        j = start
        while j < n and j in process.ended:
            results.append(judge_segment(facts, job.segments[j], process.by_segment.get(j, []), True))
            j += 1
            if process.stopped == j - 1:
                break
        if process.stopped is None and j < n:  # died (or hung) in segment j
            result = judge_segment(facts, job.segments[j], process.by_segment.get(j, []), False)
            _died(result, outcome, timeout, facts.standard)
            results.append(result)
            start = j + 1
            continue
        bad = next((r.bad_call for r in results[start:j] if r.bad_call), "")
        if job.grouped and j == n:
            results.append(CaseResult(job.segments[0].family, f"clean exit of the process that ran '{job.label}'"))
        _judge_exit(results[-1], outcome, timeout, bad, after_fatal=process.stopped is not None)
        start = j
    for k in range(n):
        if results[k].not_run and k not in first:
            again = run_job(Job(f"{job.label}, again", [job.segments[k]]), facts, binaries, timeout, memory_mb)
            results[k] = again[0]
            results[k].replayed = True
    return results


def _judge_exit(result: CaseResult, outcome: ChildOutcome, timeout: float, bad: str, after_fatal: bool) -> None:
    """The exit of a process that ended by itself, judged with ``result`` (``bad``: its first bad call)."""
    done = any(r.get("done") for r in outcome.records)
    when = "after a Fatal status" if after_fatal else "after the case"
    if outcome.timed_out:
        result.add_failure("hang", f"the process did not exit within {timeout:g} s {when}", bad)
    elif not done or outcome.returncode != 0:
        result.add_failure("abnormal exit", f"{when}: {_exit_text(outcome.returncode)}", bad)
    else:
        return
    result.returncode, result.stderr = outcome.returncode, outcome.stderr[-1500:]


def _run_host(job: Job, timeout: float) -> CaseResult:
    segment = job.segments[0]
    result = CaseResult(segment.family, segment.description, probes={"host": job.host[0]})
    outcome = run_child(job.host[1], None, timeout)
    if outcome.timed_out:
        result.add_failure("hang", f"{job.host[0]} did not end within {timeout:g} s")
    elif outcome.returncode != 0:
        done = any(r.get("done") for r in outcome.records)
        result.add_failure(
            "abnormal exit", f"{job.host[0]}: {_exit_text(outcome.returncode)}{' after the run' if done else ''}"
        )
    result.returncode, result.stderr = outcome.returncode, outcome.stderr[-1500:] if outcome.returncode else ""
    return result
