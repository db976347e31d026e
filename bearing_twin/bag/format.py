"""
The one format tag of bearing_twin's bags and the keys under which it stores its metadata.

A live recording, every one of its segments, its ``recording.json`` and the output bag of an
offline replay all carry :data:`FORMAT`; the replay follows the event log of a bag whose
metadata (:data:`META_KEY`) has it (:mod:`bearing_twin.bag.recording`).
"""

FORMAT = 'bearing_twin.twin_node/1'
"""Format tag of the recording metadata, the segments and the replay's output bags."""

META_KEY = 'bearing_twin.metadata'
"""Key of the recording's metadata (JSON) in each bag's ``custom_data``."""

SEGMENT_KEY = 'bearing_twin.segment'
"""Key of the segment number (decimal string) in each bag's ``custom_data``."""

SIDECAR = 'recording.json'
"""Name of the metadata file at the top of a segmented recording."""
