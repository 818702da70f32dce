"""SIGINT and SIGTERM as exceptions that reach the program, wherever the signal lands.

Python runs a signal handler at the next bytecode of the main thread, wherever that is, and
some places cannot pass an exception on: a ctypes callback (llvmlite calls one, numba's object
cache hook, for every module a numba compile emits), a weakref callback (the import system's
module locks use them), a `__del__`. An exception raised there is "unraisable": Python prints
"Exception ignored in ..." with a traceback and goes on as if no signal had come, so a Ctrl-C or
a SIGTERM during a compile or an import was lost and the command ran to its end.

`raise_on_signal` raises KeyboardInterrupt or `Terminated`; if that exception turns out to be
unraisable, `sys.unraisablehook` (which this module wraps while one of its handlers has
raised) takes it instead of printing it, and the signal is delivered again at the next call
or return of Python code (a profile hook that lives only until then), where it propagates.
`deliverable` gives any handler that may raise the same treatment.
"""
from __future__ import annotations

import signal
import sys

__all__ = ["Terminated", "deliverable", "forget_caught_interrupt", "raise_on_signal"]


class Terminated(BaseException):
    """SIGTERM, raised where the program is (like KeyboardInterrupt for SIGINT). Not an
    Exception, so no `except Exception` on the way swallows it; the CLI ends on it with one line
    and exit code 143, a drive with the robot stopped."""


_next_hook = None  # the unraisablehook ours stands in front of
_deferred: list[int] = []  # signals waiting for a place where they can raise, in arrival order


def _rescue(unraisable) -> None:
    signum = getattr(unraisable.exc_value, "ismc_signal", None)
    if signum is None:
        return (_next_hook or sys.__unraisablehook__)(unraisable)
    _defer(signum)


def _defer(signum: int) -> None:
    _deferred.append(signum)
    if len(_deferred) > 1:  # the hook is already waiting
        return
    previous = sys.getprofile()

    def watch(frame, event, arg):
        if previous is not None:
            previous(frame, event, arg)
        if frame.f_code in _OURS:  # still in the unraisable hook, on its way back to where it was called
            return
        sys.setprofile(previous)
        pending = list(_deferred)
        _deferred.clear()
        for s in pending:
            signal.raise_signal(s)  # runs the handler here, in ordinary code (or, if not, again)

    sys.setprofile(watch)


_OURS = (_rescue.__code__, _defer.__code__)


def deliverable(handler):
    """`handler` (a signal handler, `signal.signal`'s kind) whose exception is never lost: if
    it raises where Python cannot propagate it, the signal is delivered again at the next call
    or return of Python code."""
    def handle(signum, frame):
        global _next_hook
        if sys.unraisablehook is not _rescue:
            _next_hook, sys.unraisablehook = sys.unraisablehook, _rescue
        try:
            handler(signum, frame)
        except BaseException as exc:
            exc.ismc_signal = signum
            raise
    handle.__wrapped__ = handler
    return handle


def _raise(signum, frame):
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Terminated


raise_on_signal = deliverable(_raise)
raise_on_signal.__doc__ = """The handler for SIGINT and SIGTERM: raises KeyboardInterrupt or
`Terminated`, delivered again where it can propagate if it was raised where it cannot."""


def forget_caught_interrupt() -> None:
    """Clear CPython's "unhandled KeyboardInterrupt" flag before the program ends on an interrupt
    it caught. `exec` of a string sets that flag when a KeyboardInterrupt leaves the code it
    runs, and nothing clears it when the exception is caught further out (numba's compile runs
    such code): the interpreter would then kill itself with SIGINT at exit, whatever exit code
    the program returned. Each `exec` of a string clears it first (CPython's `run_eval_code_obj`),
    so an empty one does."""
    exec("pass")
