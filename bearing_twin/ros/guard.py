"""
One guard for every callback of a node: an exception is logged and counted, never raised.

rclpy's executor lets an exception of a callback out of ``spin``, which ends the node. The
twin node creates its timers, subscriptions, services and parameter callbacks through the
guard (:class:`GuardedNode`), and so do the parts of rclpy that create them on the node: the
time source's ``/clock`` subscription and the parameter services. The ``/clock``
subscription is taken as raw bytes and decoded inside the guard, so that neither a value
rclpy refuses (``sec`` < 0: "Seconds value must not be negative") nor bytes that do not
decode reach the executor; such a ``/clock`` message is ignored, and the clock keeps its
last good value.
"""

from __future__ import annotations

import functools
import inspect
import math
import time
from typing import Any, Callable

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMessage

CLOCK_TOPIC = '/clock'
"""The topic of the time source (rclpy's ``rclpy.time_source.CLOCK_TOPIC``)."""

LOG_PERIOD_S = 5.0
"""Shortest interval between two log lines about the same callback, s (steady clock)."""

MESSAGE_MAX = 300
"""Longest reason in a log line, characters."""


def one_line(exc: BaseException, limit: int = MESSAGE_MAX) -> str:
    """Return an exception as one line of at most ``limit`` characters."""
    text = ' '.join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[:limit - 3] + '...'


class CallbackGuard:
    """Calls callbacks; counts and logs (once per :data:`LOG_PERIOD_S` each) what they raise."""

    def __init__(self, log: Callable[[str], None]) -> None:
        self._log = log
        self.errors: dict[str, int] = {}
        """Exceptions caught since the start, per callback."""
        self.last_error = ''
        """The last one, as ``where: reason``."""
        self._logged: dict[str, float] = {}

    @property
    def total(self) -> int:
        """Return the exceptions caught since the start, in all callbacks."""
        return sum(self.errors.values())

    def caught(self, where: str, exc: BaseException) -> None:
        """Count an exception of callback ``where``; log it unless logged in the last period."""
        n = self.errors[where] = self.errors.get(where, 0) + 1
        self.last_error = f'{where}: {one_line(exc)}'
        now = time.monotonic()
        if now - self._logged.get(where, -math.inf) >= LOG_PERIOD_S:
            self._logged[where] = now
            self._log(f'{where} failed, ignored ({n} since start): {one_line(exc)}')

    def wrap(self, where: str, callback: Callable,
             default: Callable[..., Any] = lambda *args: None) -> Callable:
        """
        Return ``callback`` guarded: on an exception, ``default(*args)`` is returned.

        The wrapper keeps the callback's signature (rclpy inspects it to choose the
        arguments of a subscription callback).
        """
        if inspect.iscoroutinefunction(callback):
            @functools.wraps(callback)
            async def guarded_async(*args: Any) -> Any:
                try:
                    return await callback(*args)
                except Exception as exc:  # noqa: B902 - nothing leaves a callback
                    self.caught(where, exc)
                    return default(*args)
            return guarded_async

        @functools.wraps(callback)
        def guarded(*args: Any) -> Any:
            try:
                return callback(*args)
            except Exception as exc:  # noqa: B902 - nothing leaves a callback
                self.caught(where, exc)
                return default(*args)
        return guarded


def _refused(exc_where: str) -> Callable[..., SetParametersResult]:
    def default(*args: Any) -> SetParametersResult:
        return SetParametersResult(successful=False,
                                   reason=f'{exc_where} failed (see the log)')
    return default


class GuardedNode(Node):
    """
    A node whose every callback goes through one :class:`CallbackGuard` (``self.guard``).

    The guard is made on first use: rclpy's Node.__init__ already creates the time source's
    subscription and the parameter services through these methods.
    """

    @property
    def guard(self) -> CallbackGuard:
        """Return the callback guard of this node, which logs at ERROR, throttled."""
        guard = self.__dict__.get('_callback_guard')
        if guard is None:
            guard = self.__dict__['_callback_guard'] = CallbackGuard(
                lambda line: self.get_logger().error(line))
        return guard

    def create_subscription(self, msg_type: Any, topic: str, callback: Callable,
                            qos_profile: Any, **kwargs: Any) -> Any:
        if topic == CLOCK_TOPIC and msg_type is ClockMessage and not kwargs.get('raw'):
            # the time source's: decoded here, inside the guard (any bytes, any values)
            def on_clock(data: bytes) -> None:
                callback(deserialize_message(data, ClockMessage))
            kwargs['raw'] = True
            return super().create_subscription(msg_type, topic,
                                               self.guard.wrap(f'{CLOCK_TOPIC} message',
                                                               on_clock),
                                               qos_profile, **kwargs)
        return super().create_subscription(msg_type, topic,
                                           self.guard.wrap(f'{topic} callback', callback),
                                           qos_profile, **kwargs)

    def create_timer(self, timer_period_sec: float, callback: Callable, *args: Any,
                     **kwargs: Any) -> Any:
        name = getattr(callback, '__name__', 'timer')
        return super().create_timer(timer_period_sec, self.guard.wrap(f'timer {name}', callback),
                                    *args, **kwargs)

    def create_service(self, srv_type: Any, srv_name: str, callback: Callable,
                       **kwargs: Any) -> Any:
        # on an exception the service answers with the default (empty) response
        return super().create_service(srv_type, srv_name,
                                      self.guard.wrap(f'service {srv_name}', callback,
                                                      lambda request, response: response),
                                      **kwargs)

    def _wrapped(self, kind: str, callback: Callable, wrapper: Callable) -> Callable:
        """Keep the guard's wrapper of a parameter callback, so that it can be removed."""
        wrappers = self.__dict__.setdefault('_parameter_wrappers', {})
        wrappers.setdefault((kind, callback), []).append(wrapper)
        return wrapper

    def _unwrapped(self, kind: str, callback: Callable) -> Callable:
        """Return (and forget) a wrapper that stands for ``callback`` in rclpy's list."""
        wrappers = self.__dict__.get('_parameter_wrappers', {})
        kept = wrappers.get((kind, callback))
        if not kept:
            return callback  # never added: rclpy's remove raises, as for any node
        wrapper = kept.pop()
        if not kept:
            del wrappers[(kind, callback)]
        return wrapper

    def add_on_set_parameters_callback(self, callback: Callable) -> None:
        super().add_on_set_parameters_callback(self._wrapped('on', callback, self.guard.wrap(
            'parameter check', callback, _refused('parameter check'))))

    def remove_on_set_parameters_callback(self, callback: Callable) -> None:
        super().remove_on_set_parameters_callback(self._unwrapped('on', callback))

    def add_pre_set_parameters_callback(self, callback: Callable) -> None:
        super().add_pre_set_parameters_callback(self._wrapped('pre', callback, self.guard.wrap(
            'parameter pre-set', callback, lambda params: params)))

    def remove_pre_set_parameters_callback(self, callback: Callable) -> None:
        super().remove_pre_set_parameters_callback(self._unwrapped('pre', callback))

    def add_post_set_parameters_callback(self, callback: Callable) -> None:
        super().add_post_set_parameters_callback(self._wrapped('post', callback, self.guard.wrap(
            'parameter post-set', callback)))

    def remove_post_set_parameters_callback(self, callback: Callable) -> None:
        super().remove_post_set_parameters_callback(self._unwrapped('post', callback))
