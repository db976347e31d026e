"""
TwinRunner: the twin, its input buffers, the skid alarm and its health, driven by events.

The live node (``bearing_twin.node``) never calls the :class:`~bearing_twin.model.Twin`
directly: it turns every received sample, timer tick, service call and parameter change into
an event (``docs/architecture.md``) and hands it to :meth:`TwinRunner.apply`. The offline
replay applies the recorded events, in order, to a fresh runner built from the recorded
parameters (:func:`runner_from_metadata`) and reproduces the live outputs to rounding.

Events are plain dicts; times ``t`` are seconds on the node's clock:

==========  ==========================================  =======================================
kind        fields                                      effect
==========  ==========================================  =======================================
``speed``   ``t``, ``value`` (rad/s)                    one shaft-speed sample
``load``    ``t``, ``value`` (N)                        one radial-load sample
``chunk``   ``t``; optional ``compute_s``, ``lag_s``    advance the twin up to ``t``; returns a
            (wall figures of the previous chunk)        :class:`StepResult` to publish
``reset``   ``t``, optional ``reason``                  restart the twin at the current inputs
``params``  ``t``, ``values`` (dict)                    run-time parameter change
==========  ==========================================  =======================================

Everything here depends only on the event sequence, never on the wall clock: the wall
figures (compute time, lag) enter only as fields of chunk events measured by the caller.
No rclpy here; the message field dicts (:func:`diagnostics_fields`, :func:`skid_fields`,
:func:`output_fields`) are plain data that both the node and the bag tooling turn into
messages.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from .alarms import AlarmSettings, AlarmState, ERROR, LEVEL_NAMES, OK, SkidAlarm, WARN
from .model import (ModelDivergedError, Outputs, ParameterError, Profile, resolve_bearing,
                    SampleBuffer, Twin, TwinConfig)
from .model.inputs import RPM
from .model.params import BearingParams, params_from_dict
from .topics import output_messages

FORMAT = 'bearing_twin.twin_node/1'
"""Format tag of the recording metadata written by :func:`recording_metadata`."""

EVENT_KINDS = ('speed', 'load', 'chunk', 'reset', 'params')

TIME_TOLERANCE = 1e-9
"""A chunk this far (s) before the model time is a backwards time jump."""


# ----------------------------------------------------------------------------------------
# Parameters of the node, as plain data
# ----------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """
    One node parameter.

    Fields:
        name: ROS parameter name (dots nest in YAML).
        default: default value; its Python type is the parameter type.
        description: one line for ``ros2 param describe``.
        unit: SI unit ('' for none).
        low: lowest allowed value (numbers), or None.
        high: highest allowed value (numbers), or None.
        read_only: structural parameter, fixed at start-up.
        choices: allowed values (strings), or ().

    """

    name: str
    default: Any
    description: str
    unit: str = ''
    low: float | None = None
    high: float | None = None
    read_only: bool = True
    choices: tuple = ()

    def check(self, value: Any) -> str | None:
        """Return None if value is allowed, else the reason it is not."""
        kind = type(self.default)
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f'{self.name} must be a number, got {value!r}'
            if not math.isfinite(value):
                return f'{self.name} must be finite, got {value}'
        elif kind is bool:
            if not isinstance(value, bool):
                return f'{self.name} must be true or false, got {value!r}'
        elif kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                return f'{self.name} must be an integer, got {value!r}'
        elif not isinstance(value, kind):
            return f'{self.name} must be a {kind.__name__}, got {value!r}'
        unit = f' {self.unit}' if self.unit else ''
        if self.low is not None and value < self.low:
            return f'{self.name} = {value}{unit} is below its range [{self.low}, {self.high}]'
        if self.high is not None and value > self.high:
            return f'{self.name} = {value}{unit} is above its range [{self.low}, {self.high}]'
        if self.choices and value not in self.choices:
            return f'{self.name} = {value!r} is not one of {", ".join(self.choices)}'
        return None


PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('bearing', '6304', 'bearing preset name (6304, harris1966) or a bearing YAML '
              'file path'),
    ParamSpec('dt', 1e-5, 'RK4 time step of the model', 's', 1e-7, 1e-3),
    ParamSpec('chunk_period', 0.01, 'timer period: the twin advances and publishes once per '
              'period (node clock)', 's', 0.001, 1.0),
    ParamSpec('max_catchup_s', 0.1, 'longest span one chunk integrates; the rest of a longer '
              'clock step is dropped and reported', 's', 0.001, 10.0),
    ParamSpec('slip_min_speed', 10.0, 'below this |shaft speed| the slip ratios are NaN',
              'rad/s', 0.0, 1e4),
    ParamSpec('speed_source', 'float64', 'shaft speed input: float64 (std_msgs/Float64 on '
              'shaft_speed) or joint_state (sensor_msgs/JointState on joint_states)',
              choices=('float64', 'joint_state')),
    ParamSpec('joint_name', '', 'joint of the JointState input whose velocity is the shaft '
              'speed (empty: the first joint)'),
    ParamSpec('load_source', 'float64', 'radial load input: float64 (std_msgs/Float64 on '
              'radial_load) or wrench (geometry_msgs/WrenchStamped on radial_load_wrench)',
              choices=('float64', 'wrench')),
    ParamSpec('load_axes', 'xy', 'force components of the wrench that make the radial load: '
              'their Euclidean norm (one or two of x, y, z)',
              choices=('x', 'y', 'z', 'xy', 'xz', 'yz')),
    ParamSpec('input_queue_depth', 1000, 'depth of the input subscriptions (sensor-data QoS: '
              'best effort, volatile); samples wait here until the next chunk (or every 0.1 s) '
              'takes them, and a full queue drops the oldest', 'messages', 1, 10000),
    ParamSpec('max_shaft_speed', 2000.0, 'speed samples with |value| above this are rejected',
              'rad/s', 1.0, 1e5, read_only=False),
    ParamSpec('max_radial_load', 1e4, 'load samples above this are rejected (negative ones '
              'always)', 'N', 0.0, 1e7, read_only=False),
    ParamSpec('input_timeout_s', 0.5, 'an input with no accepted sample for this long is '
              'flagged stale', 's', 0.001, 3600.0, read_only=False),
    ParamSpec('diagnostics_period', 1.0, 'period of /diagnostics (also sent at once on a level '
              'change), model time', 's', 0.01, 60.0),
    ParamSpec('error_hold_s', 2.0, 'the health status stays ERROR this long after a model '
              'failure', 's', 0.0, 3600.0),
    ParamSpec('hardware_id', '', 'hardware_id of the diagnostics (empty: the bearing name)'),
    ParamSpec('alarm.warn_pct', 10.0, 'cage slip ratio that raises the WARN skid alarm', '%',
              0.01, 1000.0, read_only=False),
    ParamSpec('alarm.error_pct', 30.0, 'cage slip ratio that raises the ERROR skid alarm '
              '(>= warn)', '%', 0.01, 1000.0, read_only=False),
    ParamSpec('alarm.hysteresis_pct', 2.0, 'a level clears only below its threshold minus '
              'this', '%', 0.0, 100.0, read_only=False),
    ParamSpec('alarm.hold_s', 0.2, 'a level change must be called for this long first '
              '(model time)', 's', 0.0, 60.0, read_only=False),
    ParamSpec('alarm.min_speed', 50.0, 'the skid alarm is armed only at |shaft speed| >= '
              'this (disarmed below 95 % of it)', 'rad/s', 0.0, 1e4, read_only=False),
    ParamSpec('alarm.include_element_slip', False, 'also raise the alarm on the largest '
              '|element slip ratio|', read_only=False),
    ParamSpec('record_dir', '', 'record inputs, outputs, diagnostics and the event log to this '
              'directory of bag segments (empty: off)'),
    ParamSpec('record_storage', 'mcap', 'storage of the recorded bags',
              choices=('mcap', 'sqlite3')),
    ParamSpec('record_segment_s', 5.0, 'wall-clock life of one recorded bag segment', 's',
              0.1, 3600.0),
)
"""Every parameter of ``twin_node``, in declaration order."""

PARAMETER_SPECS = {spec.name: spec for spec in PARAMETERS}
RUNTIME_PARAMETERS = tuple(spec.name for spec in PARAMETERS if not spec.read_only)
"""Parameters that may change while the node runs (validated; refused with a reason)."""

EXTRA_KEYS = ('node_name',)
"""Keys of a parameter dict that are not ROS parameters (the node's fully qualified name)."""


def default_parameters() -> dict[str, Any]:
    """Every parameter at its default, as a plain dict."""
    return {spec.name: spec.default for spec in PARAMETERS}


def check_parameters(values: dict[str, Any], runtime_only: bool = False,
                     base: dict[str, Any] | None = None) -> str | None:
    """
    Validate a (partial) parameter dict; return None or the reason of the first refusal.

    With ``runtime_only`` a read-only parameter is refused too. Cross-checks (warn <= error,
    hysteresis < warn) take the names not given from ``base`` (default: the defaults).
    """
    for name, value in values.items():
        if name in EXTRA_KEYS:
            continue
        spec = PARAMETER_SPECS.get(name)
        if spec is None:
            return f'unknown parameter {name!r}'
        if runtime_only and spec.read_only:
            return f'{name} is read-only: it is fixed at start-up'
        reason = spec.check(value)
        if reason:
            return reason
    merged = default_parameters()
    merged.update(base or {})
    merged.update(values)
    return alarm_settings(merged, check=False).check()


def alarm_settings(values: dict[str, Any], check: bool = True) -> AlarmSettings:
    """Alarm settings from a full parameter dict."""
    kwargs = {
        'warn_pct': float(values['alarm.warn_pct']),
        'error_pct': float(values['alarm.error_pct']),
        'hysteresis_pct': float(values['alarm.hysteresis_pct']),
        'hold_s': float(values['alarm.hold_s']), 'min_speed': float(values['alarm.min_speed']),
        'include_element_slip': bool(values['alarm.include_element_slip'])}
    if check:
        return AlarmSettings(**kwargs)
    obj = object.__new__(AlarmSettings)
    for key, value in kwargs.items():
        object.__setattr__(obj, key, value)
    return obj


@dataclasses.dataclass(frozen=True)
class RunnerSettings:
    """
    Settings of a runner beyond the bearing and the numerics (see :data:`PARAMETERS`).

    Fields:
        chunk_period: nominal chunk period, s (informational: chunks follow the events).
        max_catchup_s: longest span integrated by one chunk, s.
        input_timeout_s: an input without accepted samples for this long is stale, s.
        max_shaft_speed: |speed| samples above this are rejected, rad/s.
        max_radial_load: load samples above this are rejected, N.
        diagnostics_period: period of the diagnostics, model time, s.
        error_hold_s: health stays ERROR this long after a model failure, s.
        keep_s: accepted samples are kept this long behind the newest, s.
        name: prefix of the diagnostic status names (the node's name).
        hardware_id: hardware_id of the diagnostic statuses.
        alarm: skid alarm thresholds.

    """

    chunk_period: float = 0.01
    max_catchup_s: float = 0.1
    input_timeout_s: float = 0.5
    max_shaft_speed: float = 2000.0
    max_radial_load: float = 1e4
    diagnostics_period: float = 1.0
    error_hold_s: float = 2.0
    keep_s: float = 1.0
    name: str = 'twin_node'
    hardware_id: str = ''
    alarm: AlarmSettings = dataclasses.field(default_factory=AlarmSettings)


def complete_parameters(values: dict[str, Any]) -> dict[str, Any]:
    """Return the defaults updated by ``values``, validated (ParameterError with a reason)."""
    full = default_parameters()
    full.update(values)
    reason = check_parameters(full)
    if reason:
        raise ParameterError(reason)
    return full


def split_parameters(values: dict[str, Any], bearing: BearingParams | None = None
                     ) -> tuple[BearingParams, TwinConfig, RunnerSettings]:
    """
    Bearing, twin config and runner settings from a plain dict of node parameters.

    Missing names take their defaults. ``bearing`` (e.g. the definition stored in a
    recording) replaces the lookup of the ``bearing`` parameter.
    """
    full = complete_parameters(values)
    params = bearing if bearing is not None else resolve_bearing(str(full['bearing']))
    config = TwinConfig(dt=float(full['dt']), slip_min_speed=float(full['slip_min_speed']))
    settings = RunnerSettings(
        chunk_period=float(full['chunk_period']), max_catchup_s=float(full['max_catchup_s']),
        input_timeout_s=float(full['input_timeout_s']),
        max_shaft_speed=float(full['max_shaft_speed']),
        max_radial_load=float(full['max_radial_load']),
        diagnostics_period=float(full['diagnostics_period']),
        error_hold_s=float(full['error_hold_s']),
        keep_s=max(1.0, 2.0 * float(full['max_catchup_s'])),
        name=str(full.get('node_name') or 'twin_node'),
        hardware_id=str(full['hardware_id'] or params.name),
        alarm=alarm_settings(full))
    return params, config, settings


def runner_from_parameters(values: dict[str, Any],
                           bearing: BearingParams | None = None) -> 'TwinRunner':
    """Build a fresh runner from a plain dict of node parameters (:func:`split_parameters`)."""
    params, config, settings = split_parameters(values, bearing)
    return TwinRunner(params, config, settings)


def recording_metadata(values: dict[str, Any], params: BearingParams) -> dict[str, Any]:
    """
    Metadata stored with a recording: everything a replay needs to rebuild the runner.

    ``parameters`` is the complete parameter dict (with ``node_name``), ``bearing`` the full
    bearing definition (so a bearing given as a YAML file replays without the file).
    """
    full = complete_parameters(values)
    return {'format': FORMAT, 'parameters': full, 'bearing': params.to_dict(),
            'events_topic': 'events', 'event_kinds': list(EVENT_KINDS)}


def runner_from_metadata(metadata: dict[str, Any]) -> 'TwinRunner':
    """Build a fresh runner from :func:`recording_metadata` (the replay's starting point)."""
    if metadata.get('format') != FORMAT:
        raise ParameterError(f'recording metadata has format {metadata.get("format")!r}, '
                             f'expected {FORMAT!r}')
    bearing = metadata.get('bearing')
    params = params_from_dict(bearing, source='recorded bearing') if bearing else None
    return runner_from_parameters(metadata['parameters'], params)


# ----------------------------------------------------------------------------------------
# Health and results
# ----------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Health:
    """
    The twin's own health after a chunk (a snapshot; deterministic in the events).

    Fields:
        level: OK, WARN or ERROR.
        message: one line summarising the worst problem.
        chunks: chunks applied since start.
        model_time_s: model time integrated since start, s.
        span_s: clock span of the last chunk, s.
        dropped_last_s: time dropped in the last chunk (catch-up cap), s.
        dropped_total_s: time dropped since start, s.
        compute_s: wall time of the previous chunk, s (NaN if not measured).
        lag_s: node-clock delay from the previous chunk's tick to its publication, s.
        real_time_factor: previous chunk span / its compute time (> 1 keeps up).
        speed_stale: no accepted speed sample for input_timeout_s.
        load_stale: no accepted load sample for input_timeout_s.
        speed_age_s: time since the last accepted speed sample, s (inf if none).
        load_age_s: time since the last accepted load sample, s (inf if none).
        speed_accepted: accepted speed samples.
        speed_rejected: rejected speed samples.
        load_accepted: accepted load samples.
        load_rejected: rejected load samples.
        rejected_by_reason: rejected samples by input and reason class.
        last_rejected: reason of the last rejected sample ('' if none).
        resets: resets since start.
        last_reset: reason of the last reset.
        failures: model failures since start.
        last_failure: message of the last model failure.

    """

    level: int
    message: str
    chunks: int
    model_time_s: float
    span_s: float
    dropped_last_s: float
    dropped_total_s: float
    compute_s: float
    lag_s: float
    real_time_factor: float
    speed_stale: bool
    load_stale: bool
    speed_age_s: float
    load_age_s: float
    speed_accepted: int
    speed_rejected: int
    load_accepted: int
    load_rejected: int
    rejected_by_reason: dict
    last_rejected: str
    resets: int
    last_reset: str
    failures: int
    last_failure: str


@dataclasses.dataclass(frozen=True)
class StepResult:
    """
    What a chunk (or a reset) produces: one output row and the alarm and health states.

    Fields:
        t: model time of the outputs, s (node clock).
        outputs: the Outputs row at the chunk end (Twin.sample(), node-clock times).
        alarm: skid alarm state.
        health: twin health.
        publish_diagnostics: /diagnostics is due with this result.
        skid_changed: the skid Bool changed (or is published for the first time).
        reset_reason: why the twin was reset by this event ('' if it was not).
        settings: settings in force (thresholds for the diagnostics).
        bearing: bearing name.

    """

    t: float
    outputs: Outputs
    alarm: AlarmState
    health: Health
    publish_diagnostics: bool
    skid_changed: bool
    reset_reason: str
    settings: RunnerSettings
    bearing: str


def _reason_class(reason: str) -> str:
    if 'not finite' in reason:
        return 'not finite'
    if 'does not increase' in reason:
        return 'time not increasing'
    if 'below the limit' in reason:
        return 'below limit'
    if 'above the limit' in reason:
        return 'above limit'
    return 'other'


# ----------------------------------------------------------------------------------------
class TwinRunner:
    """
    The twin of one bearing driven by events (see the module docstring).

    Times in events are node-clock seconds. Internally they are taken relative to an epoch
    (the whole second of the first timed event) so that the model keeps sub-microsecond
    resolution with wall-clock times around 1.7e9 s.
    """

    def __init__(self, params: BearingParams, config: TwinConfig | None = None,
                 settings: RunnerSettings | None = None) -> None:
        self.params = params
        self.config = config or TwinConfig()
        self.settings = settings or RunnerSettings()
        s = self.settings
        self.twin = Twin(params, self.config)
        self.speed = SampleBuffer('shaft speed', 'rad/s', -s.max_shaft_speed,
                                  s.max_shaft_speed, keep=s.keep_s)
        self.load = SampleBuffer('radial load', 'N', 0.0, s.max_radial_load, keep=s.keep_s)
        self.alarm = SkidAlarm(s.alarm)
        self.epoch: float | None = None
        self.started = False
        self.chunks = 0
        self.model_time = 0.0
        self.dropped_total = 0.0
        self.resets = 0
        self.last_reset = ''
        self.failures = 0
        self.last_failure = ''
        self.rejected_by_reason: dict[str, int] = {}
        self.last_rejected = ''
        self.param_refusals = 0
        self.last_param_refusal = ''
        self._error_until = -math.inf
        self._last_reject_t = -math.inf
        self._last_drop_t = -math.inf
        self._last_diag_t = -math.inf
        self._last_health_level = -1
        self._last_skid: bool | None = None
        self._span = 0.0
        self._dropped_last = 0.0
        self._prev_span = math.nan
        self._compute = math.nan
        self._lag = math.nan

    def warm_up(self) -> float:
        """
        Compile the kernel before the first chunk (numba); return the time it took, s.

        Runs a few steps on a throwaway twin: the runner's own state is untouched.
        """
        import time
        start = time.perf_counter()
        twin = Twin(self.params, self.config)
        twin.advance(5 * self.config.dt, Profile.constant(100.0), Profile.constant(1.0),
                     record=False)
        twin.sample()
        return time.perf_counter() - start

    # ------------------------------------------------------------------------------------
    def apply(self, event: dict) -> StepResult | None:
        """
        Apply one event; return a StepResult for chunk and reset events, else None.

        Bad samples are rejected and counted, never raised; an unknown event kind or a
        missing field raises ValueError (a bug of the caller, not bad input).
        """
        kind = event.get('kind')
        if kind == 'speed' or kind == 'load':  # first: one event per input sample
            self._add_sample(self.speed if kind == 'speed' else self.load, kind,
                             self._event_time(event), float(event['value']))
            return None
        if kind not in EVENT_KINDS:
            raise ValueError(f'unknown event kind {kind!r} (expected one of '
                             f'{", ".join(EVENT_KINDS)})')
        if kind == 'params':
            self._apply_params(event)
            return None
        t = self._event_time(event)
        if not math.isfinite(t):
            raise ValueError(f'{kind} event time is not finite: {t}')
        if kind == 'reset':
            return self._reset(t, str(event.get('reason') or 'reset requested'))
        return self._chunk(t, event)

    def check_params(self, values: dict[str, Any]) -> str | None:
        """Reason to refuse a run-time change of these parameters, or None to accept."""
        return check_parameters(values, runtime_only=True, base=self.parameter_values())

    def parameter_values(self) -> dict[str, Any]:
        """Return the current values of the run-time parameters."""
        s = self.settings
        a = s.alarm
        return {'max_shaft_speed': s.max_shaft_speed, 'max_radial_load': s.max_radial_load,
                'input_timeout_s': s.input_timeout_s, 'alarm.warn_pct': a.warn_pct,
                'alarm.error_pct': a.error_pct, 'alarm.hysteresis_pct': a.hysteresis_pct,
                'alarm.hold_s': a.hold_s, 'alarm.min_speed': a.min_speed,
                'alarm.include_element_slip': a.include_element_slip}

    # ------------------------------------------------------------------------------------
    def _event_time(self, event: dict) -> float:
        """Time of an event (s, node clock); the first finite one sets the epoch."""
        t = float(event['t'])
        if self.epoch is None and math.isfinite(t):
            self.epoch = float(math.floor(t))
        return t

    def _rel(self, t: float) -> float:
        return t - (self.epoch or 0.0)

    def _add_sample(self, buffer: SampleBuffer, name: str, t: float, value: float) -> None:
        reason = buffer.add(self._rel(t) if math.isfinite(t) else t, value)
        if reason is not None:
            key = f'{name}: {_reason_class(reason)}'
            self.rejected_by_reason[key] = self.rejected_by_reason.get(key, 0) + 1
            self.last_rejected = reason
            if math.isfinite(t):
                self._last_reject_t = t
            elif self.started:
                self._last_reject_t = self.twin.t + (self.epoch or 0.0)

    def _apply_params(self, event: dict) -> None:
        values = event.get('values', event.get('value'))
        if not isinstance(values, dict):
            raise ValueError('a params event needs a dict of values')
        reason = self.check_params(values)
        if reason:
            self.param_refusals += 1
            self.last_param_refusal = reason
            return
        merged = self.parameter_values()
        merged.update(values)
        self.settings = dataclasses.replace(
            self.settings, max_shaft_speed=float(merged['max_shaft_speed']),
            max_radial_load=float(merged['max_radial_load']),
            input_timeout_s=float(merged['input_timeout_s']), alarm=alarm_settings(merged))
        self.speed.low = -self.settings.max_shaft_speed
        self.speed.high = self.settings.max_shaft_speed
        self.load.high = self.settings.max_radial_load
        self.alarm.configure(self.settings.alarm)

    def _inputs_at(self, t_rel: float) -> tuple[float, float]:
        return (float(self.speed.profile(since=t_rel).at(t_rel)),
                float(self.load.profile(since=t_rel).at(t_rel)))

    def _restart(self, t: float) -> None:
        speed, load = self._inputs_at(self._rel(t))
        self.twin.reset(speed, load, self._rel(t))
        self.alarm.reset(t)

    def _reset(self, t: float, reason: str) -> StepResult:
        self.resets += 1
        self.last_reset = reason
        if self.started and self._rel(t) < self.twin.t - TIME_TOLERANCE:
            self._clear_inputs(t)
        self._restart(t)
        self.started = True
        self._span = 0.0
        self._dropped_last = 0.0
        return self._result(t, reset_reason=reason)

    def _clear_inputs(self, t: float) -> None:
        """Forget the samples after a backwards time jump; keep their last values."""
        for buffer in (self.speed, self.load):
            buffer.default = buffer.last_value
            buffer.clear()
        self.epoch = float(math.floor(t))
        # markers in the old time frame would hold warnings for the whole jump
        self._error_until = -math.inf
        self._last_reject_t = -math.inf
        self._last_drop_t = -math.inf
        self._last_diag_t = -math.inf

    def _chunk(self, t: float, event: dict) -> StepResult | None:
        compute = event.get('compute_s')
        lag = event.get('lag_s')
        if compute is not None:
            self._compute = float(compute)
            self._lag = float(lag) if lag is not None else math.nan
        if not self.started:
            self.started = True
            self._restart(t)
            self.chunks += 1
            return self._result(t)
        t_rel = self._rel(t)
        span = t_rel - self.twin.t
        if span < -TIME_TOLERANCE:
            return self._reset(t, f'time jumped back by {-span:.6g} s')
        if self.twin.steps_until(t_rel) == 0:
            return None
        run = min(span, self.settings.max_catchup_s)
        dropped = span - run if span > self.settings.max_catchup_s else 0.0
        self._prev_span = self._span
        self._span = span
        self._dropped_last = dropped
        self.chunks += 1
        t_before = self.twin.t
        speed_profile = self.speed.profile(since=t_before)
        load_profile = self.load.profile(since=t_before)
        try:
            self.twin.advance(t_before + run, speed_profile, load_profile, record=False)
        except ModelDivergedError as exc:
            self.failures += 1
            self.last_failure = str(exc)
            self._error_until = t + self.settings.error_hold_s
            self.resets += 1
            self.last_reset = 'model failure'
            self._restart(t)
            return self._result(t, reset_reason='model failure')
        self.model_time += self.twin.t - t_before
        if dropped > 0.0:
            self.twin.jump_to(t_rel)
            self.dropped_total += dropped
            self._last_drop_t = t
        return self._result(t)

    # ------------------------------------------------------------------------------------
    def _age(self, buffer: SampleBuffer, t_rel: float) -> float:
        return t_rel - buffer.last_time if not buffer.empty else math.inf

    def _health(self, t: float) -> Health:
        s = self.settings
        t_rel = self._rel(t)
        speed_age = self._age(self.speed, t_rel)
        load_age = self._age(self.load, t_rel)
        speed_stale = speed_age > s.input_timeout_s
        load_stale = load_age > s.input_timeout_s
        if self._compute > 0.0 and self._prev_span > 0.0:
            rtf = self._prev_span / self._compute
        else:
            rtf = math.nan
        window = max(s.diagnostics_period, 1.0)
        problems: list[tuple[int, str]] = []
        if t < self._error_until:
            problems.append((ERROR, f'model failure: {self.last_failure}'))
        if speed_stale:
            problems.append((WARN, 'shaft speed stale' if self.speed.accepted
                             else 'no shaft speed received'))
        if load_stale:
            problems.append((WARN, 'radial load stale' if self.load.accepted
                             else 'no radial load received'))
        if t - self._last_reject_t < window:
            problems.append((WARN, f'rejected samples: {self.last_rejected}'))
        if t - self._last_drop_t < window:
            problems.append((WARN, 'twin behind the clock: time dropped'))
        if math.isfinite(rtf) and rtf < 1.0:
            problems.append((WARN, f'twin slower than real time (factor {rtf:.2f})'))
        level = max((p[0] for p in problems), default=OK)
        message = '; '.join(p[1] for p in sorted(problems, key=lambda p: -p[0])) or 'running'
        return Health(
            level=level, message=message, chunks=self.chunks, model_time_s=self.model_time,
            span_s=self._span, dropped_last_s=self._dropped_last,
            dropped_total_s=self.dropped_total, compute_s=self._compute, lag_s=self._lag,
            real_time_factor=rtf, speed_stale=speed_stale, load_stale=load_stale,
            speed_age_s=speed_age, load_age_s=load_age,
            speed_accepted=self.speed.accepted, speed_rejected=self.speed.rejected,
            load_accepted=self.load.accepted, load_rejected=self.load.rejected,
            rejected_by_reason=dict(sorted(self.rejected_by_reason.items())),
            last_rejected=self.last_rejected, resets=self.resets, last_reset=self.last_reset,
            failures=self.failures, last_failure=self.last_failure)

    def _result(self, t: float, reset_reason: str = '') -> StepResult:
        row = self.twin.sample()
        row.t = row.t + (self.epoch or 0.0)  # a fresh row: node-clock time
        t_model = float(row.t[0])
        alarm = self.alarm.update(t_model, float(row.omega_i[0]), float(row.S_c[0]),
                                  row.S_r[0])
        health = self._health(t)
        skid_changed = self._last_skid is None or self._last_skid != alarm.skid
        self._last_skid = alarm.skid
        due = (t_model >= self._last_diag_t + self.settings.diagnostics_period - 1e-9
               or alarm.changed or skid_changed or bool(reset_reason)
               or health.level != self._last_health_level)
        if due:
            self._last_diag_t = t_model
            self._last_health_level = health.level
        return StepResult(t=t_model, outputs=row, alarm=alarm, health=health,
                          publish_diagnostics=due, skid_changed=skid_changed,
                          reset_reason=reset_reason, settings=self.settings,
                          bearing=self.params.name)


# ----------------------------------------------------------------------------------------
# Message field dicts (plain data; the node and the bag tooling make messages of them)
# ----------------------------------------------------------------------------------------
def _num(value: float) -> str:
    value = float(value)
    if math.isnan(value):
        return 'nan'
    if math.isinf(value):
        return 'inf' if value > 0 else '-inf'
    return f'{value:.6g}'


def output_fields(result: StepResult) -> dict[str, dict]:
    """Field dicts of the model output topics (see :func:`bearing_twin.topics.output_messages`)."""
    return output_messages(result.outputs, 0)


def skid_fields(result: StepResult) -> dict:
    """Field dict of the latched ``skid`` std_msgs/Bool."""
    return {'data': bool(result.alarm.skid)}


def skid_status(result: StepResult) -> dict:
    """Build the skid alarm status fields: level from the slip ratios, key values."""
    out = result.outputs
    alarm = result.alarm
    a = result.settings.alarm
    omega_i = float(out.omega_i[0])
    s_r = out.S_r[0]
    with np.errstate(all='ignore'):
        max_sr = float(np.nanmax(np.abs(s_r))) if np.any(np.isfinite(s_r)) else math.nan
    if not alarm.armed:
        message = (f'not armed: shaft speed {abs(omega_i):.4g} rad/s below '
                   f'{a.min_speed:.4g} rad/s')
    elif alarm.level == OK:
        message = f'no skid: {alarm.source} slip {_num(alarm.slip_pct)} %'
    else:
        threshold = a.error_pct if alarm.level == ERROR else a.warn_pct
        message = (f'skid: {alarm.source} slip {_num(alarm.slip_pct)} % '
                   f'(threshold {threshold:.4g} %)')
    values = [
        ('shaft_speed_rad_s', _num(omega_i)),
        ('shaft_speed_rpm', _num(omega_i / RPM)),
        ('radial_load_N', _num(out.W[0])),
        ('cage_speed_rad_s', _num(out.omega_c[0])),
        ('cage_kinematic_rad_s', _num(out.omega_cr[0])),
        ('cage_slip_pct', _num(out.S_c[0])),
        ('max_element_slip_pct', _num(max_sr)),
        ('friction_power_W', _num(np.sum(out.power[0]))),
        ('sliding_energy_J', _num(out.energy_total[0])),
        ('alarm_level', LEVEL_NAMES[alarm.level]),
        ('alarm_armed', str(alarm.armed).lower()),
        ('alarm_since_s', f'{alarm.since:.6f}'),
        ('warn_pct', _num(a.warn_pct)),
        ('error_pct', _num(a.error_pct)),
    ]
    return {'level': int(alarm.level), 'name': f'{result.settings.name}: skid',
            'message': message, 'hardware_id': result.settings.hardware_id or result.bearing,
            'values': [{'key': k, 'value': v} for k, v in values]}


def health_status(result: StepResult) -> dict:
    """Build the status fields of the twin's own health (real time, inputs, failures)."""
    h = result.health
    values = [
        ('real_time_factor', _num(h.real_time_factor)),
        ('compute_ms', _num(h.compute_s * 1e3)),
        ('lag_ms', _num(h.lag_s * 1e3)),
        ('chunk_span_ms', _num(h.span_s * 1e3)),
        ('dropped_last_s', _num(h.dropped_last_s)),
        ('dropped_total_s', _num(h.dropped_total_s)),
        ('model_time_s', _num(h.model_time_s)),
        ('chunks', str(h.chunks)),
        ('speed_stale', str(h.speed_stale).lower()),
        ('load_stale', str(h.load_stale).lower()),
        ('speed_age_s', _num(h.speed_age_s)),
        ('load_age_s', _num(h.load_age_s)),
        ('speed_samples_accepted', str(h.speed_accepted)),
        ('speed_samples_rejected', str(h.speed_rejected)),
        ('load_samples_accepted', str(h.load_accepted)),
        ('load_samples_rejected', str(h.load_rejected)),
    ]
    values += [(f'rejected[{key}]', str(n)) for key, n in h.rejected_by_reason.items()]
    values += [
        ('last_rejected', h.last_rejected),
        ('resets', str(h.resets)),
        ('last_reset', h.last_reset),
        ('model_failures', str(h.failures)),
        ('last_model_failure', h.last_failure),
    ]
    return {'level': int(h.level), 'name': f'{result.settings.name}: twin health',
            'message': h.message, 'hardware_id': result.settings.hardware_id or result.bearing,
            'values': [{'key': k, 'value': v} for k, v in values]}


def diagnostics_fields(result: StepResult) -> dict:
    """
    Field dict of the /diagnostics DiagnosticArray: skid status and health status.

    ``stamp`` is the model time in s (float), as in :func:`bearing_twin.topics.output_messages`;
    levels are ints (rclpy wants them as bytes).
    """
    return {'stamp': float(result.t), 'frame_id': '',
            'status': [skid_status(result), health_status(result)]}
