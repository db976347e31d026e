"""
Bag tooling with rosbags: segmented recorder, readers, offline replay, playback.

Nothing here imports rclpy except :mod:`bearing_twin.bag.play`.
"""

from .errors import BagError
from .reader import open_bag, Recording
from .recorder import BagWriter, SegmentedRecorder

__all__ = ['BagError', 'BagWriter', 'Recording', 'SegmentedRecorder', 'open_bag']
