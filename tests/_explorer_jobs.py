"""Jobs for tests/test_explorer_pool.py (module-level, so a spawned worker can unpickle them)."""

import os
import signal
import time


def echo(x):
    return x


def sleep(seconds):
    time.sleep(seconds)  # interruptible: SIGINT -> KeyboardInterrupt
    return "slept"


def stubborn(seconds):
    """A job that a SIGINT cannot stop (compiled code that never returns to the interpreter)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    time.sleep(seconds)
    return "finished anyway"


def fail():
    raise ValueError("a job that fails")


def die():
    os._exit(7)


def pid():
    return os.getpid()
