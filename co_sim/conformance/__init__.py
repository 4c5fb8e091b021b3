"""A dynamic conformance check of any FMI 2.0 Co-Simulation FMU (``dmp-cosim check-fmu``).

``fmpy validate`` reads only the XML; this calls the binary. Every check is a list of FMI calls
(a *segment*) that :mod:`co_sim.conformance.case` runs by raw ctypes in a child process, a plain
Python host that imports only the standard library. The child reports each call as it happens, so
the record of a crash stops at the call that crashed. The parent plans the segments from the model
description, runs them (two workers), and judges the records against the FMI 2.0 Co-Simulation
state machine (spec sec. 4.2.4, :data:`ALLOWED`):

* ``crash``: killed by a signal, or died, in the middle of a case;
* ``hang``: a case ran longer than the timeout (60 s);
* ``abnormal exit``: the case was over but the process then exited non-zero or by a signal;
* ``silent NaN``: a getReal answered fmi2OK/fmi2Warning with a non-finite value (one not set so);
* ``illegal OK``: a call that is illegal answered fmi2OK (also: an instantiation that must fail
  returned an instance; a garbage serialized state was accepted);
* ``bad value accepted``: a non-finite parameter, or one outside its declared min/max, was accepted
  (exitInitializationMode, or a later setReal of a tunable, returned fmi2OK);
* ``mismatch``: a round trip that must be bit-identical was not;
* ``setup failed``: the FMU could not be instantiated with correct arguments.

Deterministic checks of one kind share a process, each with its own instances, freed at its end; a
crash ends only the case it happened in (the process is started again from the next case) and the
exit of each such process is a case of its own. Every fuzz case, every exit case and every host run
has its own process. FMUs differ in how strictly they follow the state machine, so the judge keeps a
set of states an instance may be in (see :class:`Replay`).

The modules: :mod:`~co_sim.conformance.states` (the state machine and the legality of a call),
:mod:`~co_sim.conformance.facts` (what is read from an FMU), :mod:`~co_sim.conformance.plan` (the case
families and the fuzz), :mod:`~co_sim.conformance.runner` (the child processes),
:mod:`~co_sim.conformance.judge` (judging the records), :mod:`~co_sim.conformance.report` (the whole
check, the table and the JSON) and :mod:`~co_sim.conformance.case` (the case runner).
"""

from co_sim.conformance.facts import Facts, Variable, read_facts, unpack
from co_sim.conformance.judge import CLASSES, CaseResult, Replay, judge_segment
from co_sim.conformance.plan import BAD_REALS, CheckOptions, Job, Program, Segment, fuzz_segment, host_jobs
from co_sim.conformance.report import (
    FmuReport,
    check_fmu,
    check_fmus,
    format_failures,
    format_table,
    report_json,
    write_json,
)
from co_sim.conformance.runner import RUNNER, ChildOutcome, child_env, run_child, run_job
from co_sim.conformance.states import (
    ALLOWED,
    FMI_TYPES,
    ON_OK,
    STATES,
    is_bad_parameter,
    legal_states,
    settable_states,
)

__all__ = [
    "ALLOWED",
    "BAD_REALS",
    "CLASSES",
    "FMI_TYPES",
    "ON_OK",
    "RUNNER",
    "STATES",
    "CaseResult",
    "CheckOptions",
    "ChildOutcome",
    "Facts",
    "FmuReport",
    "Job",
    "Program",
    "Replay",
    "Segment",
    "Variable",
    "check_fmu",
    "check_fmus",
    "child_env",
    "format_failures",
    "format_table",
    "fuzz_segment",
    "host_jobs",
    "is_bad_parameter",
    "judge_segment",
    "legal_states",
    "read_facts",
    "report_json",
    "run_child",
    "run_job",
    "settable_states",
    "unpack",
    "write_json",
]
