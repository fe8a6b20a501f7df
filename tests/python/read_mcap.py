"""Decodes every message of a recording.mcap with the `mcap` and `mcap-ros2-support` packages
(the format's own readers, not sbw's decoder) and prints one JSON object per message on
stdout: {"topic": ..., "log_time": ..., "msg": {field: value, ...}} (nested messages as
objects, sequences as lists, floats as strings of Python's repr: the shortest text that
reads back as the same double). Messages come in file order (per channel: cycle order).

Usage: python read_mcap.py RECORDING.mcap
Exit status 1 (with the reason on stderr) if any message does not decode.
"""

import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def plain(value):
    """A decoded ROS 2 message as JSON-able data."""
    if isinstance(value, float):
        # As text: JSON readers need not parse decimals correctly rounded (serde_json's
        # default does not); repr reads back as the same double everywhere.
        return repr(value)
    if isinstance(value, (bool, int, str)) or value is None:
        return value
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    slots = getattr(value, "__slots__", None)
    if slots:
        return {name: plain(getattr(value, name)) for name in slots}
    return {k: plain(v) for k, v in vars(value).items() if not k.startswith("_")}


def main(argv):
    if len(argv) != 2:
        print("usage: read_mcap.py RECORDING.mcap", file=sys.stderr)
        return 2
    out = sys.stdout
    with open(argv[1], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            out.write(
                json.dumps(
                    {"topic": channel.topic, "log_time": message.log_time, "msg": plain(decoded)}
                )
            )
            out.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
