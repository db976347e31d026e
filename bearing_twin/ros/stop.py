"""
A clean stop on SIGINT and SIGTERM for the twin executables: between callbacks, never inside one.

rclpy's own handler raises KeyboardInterrupt wherever the executor is, e.g. inside a chunk
after its event was recorded but before its outputs were: a recording one chunk short, which
the replay reports as a MISMATCH. Here the signals only set a flag that the spin loop checks
between callbacks; a second signal interrupts at once (a callback that hangs). Call
``rclpy.init(..., signal_handler_options=SignalHandlerOptions.NO)`` first.
"""

from __future__ import annotations

import signal
import threading
from typing import Any

import rclpy
from rclpy.executors import Executor


def stop_on_signals() -> threading.Event:
    """Install the handlers of SIGINT and SIGTERM; return the flag they set."""
    stop = threading.Event()

    def on_signal(*_: Any) -> None:
        if stop.is_set():  # a second signal: a callback hangs, stop now
            raise KeyboardInterrupt
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    return stop


def spin_until(executor: Executor, stop: threading.Event) -> None:
    """Spin ``executor`` one callback at a time until ``stop`` is set or the context ends."""
    while not stop.is_set() and rclpy.ok():
        executor.spin_once(timeout_sec=0.1)
