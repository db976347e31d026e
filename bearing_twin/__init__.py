"""bearing_twin: a live digital twin of skidding in rolling element bearings."""

__version__ = '0.1.0'
