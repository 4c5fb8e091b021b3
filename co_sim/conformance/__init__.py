"""A dynamic conformance check of any FMI 2.0 or 3.0 Co-Simulation FMU (``dmp-cosim check-fmu``).

``fmpy validate`` reads only the XML; this calls the binary. Every check is a list of FMI calls
(a *segment*) that :mod:`co_sim.conformance.case` runs by raw ctypes in a child process, a plain
Python host that imports only the standard library. The child reports each call as it happens, so
the record of a crash stops at the call that crashed. The parent plans the segments from the model
description, runs them (two workers), and judges the records against the FMI 2.0 Co-Simulation
state machine (spec sec. 4.2.4, :data:`ALLOWED`), or FMI 3.0's for an FMI 3.0 FMU (sec. 2.3 and 4.2,
:data:`~co_sim.conformance.states.ALLOWED3`; its mandatory refusals are violations, see docs/check-fmu.md).

Every finding has one class (:data:`CLASSES`, see docs/check-fmu.md):

* ``violation``: an FMI 2.0 "shall"/"must" broken, the rule cited in the finding; or a crash or hang
  on a legal call sequence;
* ``robustness``: a bad call of the caller handled badly (NULL pointers, NaN/inf/negative step sizes,
  garbage or wrong-size FMU states answered fmi2OK; a crash or hang after a bad call, which includes
  non-finite values and calls the state machine does not allow);
* ``liberty``: allowed by FMI 2.0 but refused by the strictest reading (FMI 3.0's rule cited where
  there is one): a value set outside the table of sec. 4.2.4, a status read after fmi2Error, a value
  outside min/max, an instance for a missing resource location, a garbage state of the right size.

and one kind (:data:`KINDS`): ``crash`` (killed by a signal, or died, in the middle of a case), ``hang``
(longer than the timeout), ``abnormal exit`` (the process exited non-zero or by a signal after its
cases), ``silent NaN`` (fmi2GetReal answered fmi2OK with a non-finite value after only finite values
were written), ``illegal OK`` (an illegal call answered fmi2OK, an instance where NULL was expected,
a garbage state accepted), ``bad status`` (a status the function may not return: fmi2Discard outside
fmi2SetXXX/fmi2DoStep/fmi2GetXXXStatus, sec. 2.1.3), ``bad value accepted`` (a non-finite or
out-of-range parameter accepted), ``mismatch`` (a round trip that must be bit-identical was not),
``setup failed`` (not instantiable with correct arguments). The verdict is FAIL on a violation
(``strict``: on a robustness finding too). A case whose calls could not all run (after an fmi2Fatal
every later call but fmi2FreeInstance is skipped) is *not run*, never passed; one that shared its
process with others runs again alone.

Deterministic checks of one kind share a process, each with its own instances, freed at its end; a
crash, a hang or an fmi2Fatal ends the process after the case it happened in (the next case starts a
fresh one) and the exit of every process is judged. Every fuzz case, every exit case and every host run
has its own process. FMUs differ in how strictly they follow the state machine, so the judge keeps a
set of states an instance may be in (see :class:`Replay`).

The modules: :mod:`~co_sim.conformance.states` (the state machine and the legality of a call),
:mod:`~co_sim.conformance.facts` (what is read from an FMU), :mod:`~co_sim.conformance.call_plan` (the case
families and the fuzz), :mod:`~co_sim.conformance.runner` (the child processes),
:mod:`~co_sim.conformance.judge` (judging the records), :mod:`~co_sim.conformance.report` (the whole
check, the table and the JSON) and :mod:`~co_sim.conformance.case` (the case runner).
"""

from co_sim.conformance.call_plan import BAD_REALS, CheckOptions, Job, Program, Segment, fuzz_segment, host_jobs
from co_sim.conformance.facts import DescribedVariable, Facts, read_facts, unpack
from co_sim.conformance.judge import KINDS, OUTCOMES, CaseResult, Replay, finding_text, judge_segment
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
    CLASSES,
    FMI_TYPES,
    ON_OK,
    RULES,
    STATES,
    argument_error,
    is_bad_parameter,
    legal_states,
    liberty_states,
    settable_states,
)

__all__ = [
    "ALLOWED",
    "BAD_REALS",
    "CLASSES",
    "FMI_TYPES",
    "KINDS",
    "ON_OK",
    "OUTCOMES",
    "RULES",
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
    "DescribedVariable",
    "argument_error",
    "check_fmu",
    "check_fmus",
    "child_env",
    "format_failures",
    "format_table",
    "finding_text",
    "fuzz_segment",
    "host_jobs",
    "is_bad_parameter",
    "judge_segment",
    "legal_states",
    "liberty_states",
    "read_facts",
    "report_json",
    "run_child",
    "run_job",
    "settable_states",
    "unpack",
    "write_json",
]
