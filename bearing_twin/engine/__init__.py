"""
The engine: the twin driven by events, its settings, skid alarm and diagnostics; no ROS.

``settings`` declares every node parameter once; ``runner`` is the event-driven
:class:`~bearing_twin.engine.runner.TwinRunner`; ``diagnostics`` fills the status of the
``/diagnostics`` messages; ``alarms`` is the skid alarm; ``series`` the time series of a run.
"""
