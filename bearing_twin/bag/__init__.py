"""
Bag tooling with rosbags: segmented recorder, readers, offline replay, run series.

The only package of bearing_twin that imports rosbags; nothing here imports rclpy (the
player that publishes a bag is :mod:`bearing_twin.ros.player`).
"""

from .errors import BagError, DecodeError, EncodeError, ReaderError, WriterError
from .reader import open_bag, Recording
from .recorder import BagWriter, SegmentedRecorder

__all__ = ['BagError', 'BagWriter', 'DecodeError', 'EncodeError', 'ReaderError', 'Recording',
           'SegmentedRecorder', 'WriterError', 'open_bag']
