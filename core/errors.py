"""One error tree for everything a user can get wrong or a run can hit, and the warnings for
what is accepted but outside what the text's analysis covers.

A message says where, then what is wrong, then what was expected. The CLI prints a
``FmuloopError`` as its message and exits 1; anything else is a bug and keeps its traceback.
A ``FmuloopWarning`` is printed as one ``fmuloop: warning: ...`` line and the run goes on.
"""
from __future__ import annotations


def _located(msg: str, file: str | None, line: int | None, where: str | None) -> str:
    loc = ""
    if file:
        loc = f"{file}:{line}: " if line else f"{file}: "
    if where:
        loc += f"{where}: "
    return loc + msg


#: the longest message an error carries: a longer one (a huge value quoted in it) is cut in
#: the middle, saying how much was left out
MAX_MESSAGE = 2000


def bounded(text: str, limit: int = MAX_MESSAGE) -> str:
    """``text`` of at most about ``limit`` characters: its start and end around a note of the
    characters cut out."""
    if not isinstance(text, str) or len(text) <= limit:
        return text
    head, tail = text[:limit * 3 // 4], text[-(limit // 4):]
    return f"{head} ... [{len(text) - len(head) - len(tail)} characters cut] ... {tail}"


class FmuloopError(Exception):
    """Base of all user-facing errors. Picklable whatever a subclass's ``__init__`` takes (the
    message and the attributes travel), so an error keeps its type across processes (a
    supervised run's child, a sweep worker). A message longer than ``MAX_MESSAGE`` characters
    is cut in the middle (``bounded``)."""

    def __init__(self, *args):
        super().__init__(*(bounded(a) for a in args))

    def __reduce__(self):
        return _rebuild, (type(self), str(self), self.__dict__)


def _rebuild(cls: type, text: str, state: dict) -> FmuloopError:
    err = cls.__new__(cls)
    Exception.__init__(err, text)
    err.__dict__.update(state)
    return err


class DiagramError(FmuloopError, ValueError):
    """A problem in a diagram file, located by file and line where known."""

    def __init__(self, msg: str, file: str | None = None, line: int | None = None,
                 where: str | None = None):
        self.file, self.line, self.where, self.msg = file, line, where, bounded(msg)
        super().__init__(_located(self.msg, file, line, where))


class ParameterError(FmuloopError, ValueError):
    """A block parameter with a bad value, naming block and parameter."""

    def __init__(self, block: str, param: str, msg: str):
        self.block, self.param, self.msg = block, param, bounded(msg)
        super().__init__(f"block {block!r}: parameter {param!r} {self.msg}")


class FmuloopWarning(UserWarning):
    """Base of the warnings: accepted input that a user should know about."""


class ParameterWarning(FmuloopWarning):
    """A block parameter that is valid but leaves the analysis of the text (block and parameter
    named; the runner re-issues it as a ``DiagramWarning`` at the parameter's line)."""

    def __init__(self, block: str, param: str, msg: str):
        self.block, self.param, self.msg = block, param, bounded(msg)
        super().__init__(f"block {block!r}: parameter {param!r} {self.msg}")


class DiagramWarning(FmuloopWarning):
    """A warning located in a diagram file (file:line where known)."""

    def __init__(self, msg: str, file: str | None = None, line: int | None = None,
                 where: str | None = None):
        self.file, self.line, self.where, self.msg = file, line, where, bounded(msg)
        super().__init__(_located(self.msg, file, line, where))


class WiringError(FmuloopError, ValueError):
    """A bad connection: unknown block/port, shape mismatch, doubly driven or unconnected input."""


class NonFiniteError(FmuloopError, ArithmeticError):
    """A state or signal became NaN/Inf."""

    def __init__(self, block: str, what: str, t: float):
        self.block, self.what, self.t = block, what, t
        super().__init__(f"simulation diverged at t = {t:.6g} s: block {block!r} {what} is "
                         "not finite (NaN or Inf); results up to the previous step were kept. "
                         "Try a smaller step, other gains or a different solver")


class SolverError(FmuloopError, RuntimeError):
    """The integrator failed or was configured wrongly."""


class AlgebraicLoopError(SolverError):
    """An algebraic loop (a cycle of direct feedthrough, ``cycle`` its port names) that could
    not be solved at time ``t``: ``residual`` is the scaled residual of its tear variables."""

    def __init__(self, loop: str, cycle: list[str], t: float, residual: float, what: str,
                 hint: str = ""):
        self.loop, self.cycle, self.t, self.residual = loop, list(cycle), t, residual
        super().__init__(f"{loop} {what} at t = {t:.6g} s: residual {residual:.3g}"
                         + (f"; {hint}" if hint else ""))


class CouplingError(SolverError):
    """Iterative coupling of co-simulation FMUs did not converge in a communication step."""


class FMUError(FmuloopError, RuntimeError):
    """An FMU that cannot be loaded or whose call failed."""

    def __init__(self, fmu: str, msg: str, function: str | None = None,
                 status: str | None = None, t: float | None = None):
        self.fmu, self.function, self.status, self.t = fmu, function, status, t
        parts = [f"FMU {fmu!r}"]
        if function:
            parts.append(f"{function}" + (f" returned {status}" if status else ""))
        if t is not None:
            parts.append(f"at t = {t:.6g} s")
        super().__init__(": ".join([", ".join(parts), msg]) if msg else ", ".join(parts))


class OutputError(FmuloopError, OSError):
    """Results cannot be written (output folder not creatable, disk full, ...)."""


class InputFileError(FmuloopError, ValueError):
    """An input file that cannot be read as one: missing, not a regular file (a folder, a
    FIFO, a device), larger than its cap, or an archive or XML document outside its limits or
    malformed. ``where`` names the file (and member, line), ``problem`` says what is wrong;
    the message is ``where: problem``."""

    def __init__(self, where: str, problem: str, file_level: bool = False):
        self.where, self.problem, self.file_level = str(where), problem, file_level
        super().__init__(f"{where}: {problem}")


class ResultsError(FmuloopError, ValueError):
    """A results folder or signal file that cannot be read as one (``fmuloop report``,
    ``compare``): missing, not a results folder, a malformed CSV (named with its line)."""


class LinearizationError(FmuloopError, ValueError):
    """A diagram that cannot be linearised as asked (a port that does not exist, a time off the
    grid, a sampled block in the loop, a jump at the operating point)."""


class TerminationRequested(FmuloopError):
    """A block (an FMU's ``terminateSimulation``) asked to end the run at time ``t``.

    Not a failure: the master records a last row at ``t`` (see ``Master.run``), the run ends
    there, run.json says ``terminated`` with ``t``, ``block`` and ``message``, and the CLI exits
    0 after one line. ``deferred`` is True when it is raised from an ``output`` call of the pass
    at the current grid point (a co-simulation FMU whose ``doStep`` asked to stop: the row of
    that grid point is not recorded yet); False when raised during the step after it (a
    model-exchange event at ``t``, the states already at ``t``).
    """

    def __init__(self, block: str, t: float, message: str = "", deferred: bool = False):
        self.block, self.t, self.message, self.deferred = block, float(t), message, deferred
        super().__init__(f"block {block!r} requested the end of the simulation at t = {t:.6g} s"
                         + (f": {message}" if message else ""))


class BlockError(FmuloopError, RuntimeError):
    """An exception raised inside a block's method during a run, naming the block, the method
    (``start``, ``output``, ``derivative``, ``update``, ...) and the time."""

    def __init__(self, block: str, method: str, t: float, cause: BaseException):
        self.block, self.method, self.t = block, method, t
        what = f"{type(cause).__name__}: {cause}" if str(cause) else type(cause).__name__
        super().__init__(f"block {block!r} failed in {method} at t = {t:.6g} s: {what}; "
                         "results up to the previous step were kept")


class RunCrashed(FmuloopError):
    """The process running a supervised run's time loop died (a signal such as SIGSEGV, an
    ``exit()`` inside an FMU, the out-of-memory killer); what it had flushed was published."""


class RunTimeout(FmuloopError):
    """A supervised run exceeded its wall-clock limit (``simulation.wall_timeout`` or
    ``--timeout``) and was stopped; what it had flushed was published."""


def one_line(text: object) -> str:
    """``text`` on one line: newlines and other control characters written as escapes."""
    s = str(text)
    if s.isprintable():
        return s
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in s)
