"""SIGINT and SIGTERM as exceptions that reach the program, wherever the signal lands.

Python runs a signal handler at the next bytecode of the main thread, wherever that is. Two
kinds of place must not get the exception there:

- llvmlite's own code, which numba's compile runs through. It is not written for an exception
  at any bytecode: `ExecutionEngine.add_module` hands a module to the engine in C and marks it
  owned on the next line, so an exception between the two left a module that both would free,
  and the interpreter died of SIGSEGV at exit (seen in about 1 in 70 signalled cold runs). Its
  ctypes callback (numba's object cache hook, called for every module compiled) and its
  finalizers (`ObjectRef.__del__`) cannot pass an exception on at all.
- places Python cannot raise from: a weakref callback (the import system's module locks use
  them), a finalizer. An exception there is "unraisable": Python prints "Exception ignored in
  ..." and goes on as if no signal had come.

A `deliverable` handler (`raise_on_signal` is one) therefore does not run while a frame of the
call chain belongs to llvmlite, and an exception of its that turns out unraisable is taken by
`sys.unraisablehook` (wrapped while one of these handlers has run) instead of being printed. In
both cases the signal is delivered again at the first call or return of Python code outside
llvmlite (a profile hook that lives only until then), where it propagates.
"""
from __future__ import annotations

import os
import signal
import sys

__all__ = ["Terminated", "deliverable", "forget_caught_interrupt", "install", "raise_on_signal", "restore"]


class Terminated(BaseException):
    """SIGTERM, raised where the program is (like KeyboardInterrupt for SIGINT). Not an
    Exception, so no `except Exception` on the way swallows it; the CLI ends on it with one line
    and exit code 143, a drive with the robot stopped."""


_LLVMLITE = f"{os.sep}llvmlite{os.sep}"
_next_hook = None  # the unraisablehook ours stands in front of
_deferred: list[int] = []  # signals waiting for a place where they can raise, in arrival order


def _in_llvmlite(frame) -> bool:
    while frame is not None:
        if _LLVMLITE in frame.f_code.co_filename:
            return True
        frame = frame.f_back
    return False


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
        if frame.f_code in _OURS or _in_llvmlite(frame):  # still in the hook, or in llvmlite
            return
        sys.setprofile(previous)
        pending = list(_deferred)
        _deferred.clear()
        for s in pending:
            signal.raise_signal(s)  # runs the handler here, in ordinary code (or, if not, defers again)

    sys.setprofile(watch)


_OURS = (_rescue.__code__, _defer.__code__)


def deliverable(handler):
    """`handler` (a signal handler, `signal.signal`'s kind) run only outside llvmlite's code,
    and whose exception is never lost: if it raises where Python cannot propagate it, the signal
    is delivered again at the next call or return of Python code outside llvmlite."""
    def handle(signum, frame):
        global _next_hook
        if _in_llvmlite(frame):
            _defer(signum)
            return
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
`Terminated`, outside llvmlite's code and where it can propagate (module docstring)."""


def install(handler) -> dict:
    """`handler` for SIGTERM, and for SIGINT unless SIGINT is ignored: a command started in the
    background (`&` without job control, nohup) inherits an ignored SIGINT and keeps it, as
    Python itself does. Main thread only. Returns the previous handlers, for `restore`."""
    caught = [signal.SIGTERM] + [signal.SIGINT] * (signal.getsignal(signal.SIGINT) != signal.SIG_IGN)
    return {s: signal.signal(s, handler) for s in caught}


def restore(old: dict) -> None:
    """Put back the handlers `install` returned."""
    for s, handler in old.items():
        signal.signal(s, handler)


def forget_caught_interrupt() -> None:
    """Clear CPython's "unhandled KeyboardInterrupt" flag before the program ends on an interrupt
    it caught. `exec` of a string sets that flag when a KeyboardInterrupt leaves the code it
    runs, and nothing clears it when the exception is caught further out (numba's compile runs
    such code): the interpreter would then kill itself with SIGINT at exit, whatever exit code
    the program returned. Each `exec` of a string clears it first (CPython's `run_eval_code_obj`),
    so an empty one does."""
    exec("pass")
