"""rosbag2-compatible MCAP bags without rosbag2: the writer, the reader (with truncated-tail repair), plots and
the recorder node.

``BagWriter`` (writer.py) is what the recorder node (recorder_node.py, the package's one ROS module, around the
rclpy-free bookkeeping of recording.py) calls; ``BagReader``/``repair_bag`` (reader.py) and ``plot_bag`` (plot.py)
back ``micropos bag info|plot|export|repair``; axis_streams.py and revolution.py read a run's axes and pick-up
revolution out of a bag. docs/BAGS.md describes the format. Importing this package imports no rclpy (and
plot.py imports matplotlib only when called).
"""

from .reader import (
    BagError,
    BagMessage,
    BagReader,
    MessageDecoder,
    NotABagError,
    TopicInfo,
    TopicNotFoundError,
    TruncatedBagError,
    repair_bag,
)
from .schema import MessageDefinitionError, message_definition
from .writer import BagWriteError, BagWriter, UnknownTopicError

__all__ = [
    "BagError",
    "BagMessage",
    "BagReader",
    "BagWriteError",
    "BagWriter",
    "MessageDecoder",
    "MessageDefinitionError",
    "NotABagError",
    "TopicInfo",
    "TopicNotFoundError",
    "TruncatedBagError",
    "UnknownTopicError",
    "message_definition",
    "repair_bag",
]
