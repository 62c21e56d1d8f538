"""MCAP logging of a run (design.md section 6): topic catalogue (topics), writer on the foxglove-sdk
(writer), reader (reader), the Foxglove well-known messages (foxglove), recovery of a killed run's
log (recover).

    from cosim.logging import McapLog, read_messages, read_topic_arrays, log_summary
    from cosim.logging import read_topics_arrays  # several topics in one pass
    from cosim.logging.recover import scan_log, recover
"""

from cosim.logging.reader import (LogSummary, TopicSummary, log_summary, read_messages, read_topic_arrays,
                                  read_topics_arrays)
from cosim.logging.topics import TOPICS, Field, Topic, get_topic
from cosim.logging.writer import EPOCH_ISO, EPOCH_NS, McapLog, validate_payload

__all__ = [
    "EPOCH_ISO", "EPOCH_NS", "Field", "LogSummary", "McapLog", "TOPICS", "Topic", "TopicSummary",
    "get_topic", "log_summary", "read_messages", "read_topic_arrays", "read_topics_arrays",
    "validate_payload",
]
