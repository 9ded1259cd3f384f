#!/usr/bin/env python3
"""Decode a nullstiff MCAP file with the Python mcap + mcap-ros2-support readers.

Checks that a file we write is readable by an independent ROS 2 decoder (the one Foxglove's and
rosbag2's Python tooling is built on): every message decodes with the embedded ros2msg schema, and
the metadata and attachments are listed.

    CARGO_TARGET_DIR=... cargo test -p nullstiff-schemas --test mcap_files   # writes the file below
    python3 schemas/scripts/check_with_python.py $CARGO_TARGET_DIR/tmp/nullstiff-schemas-trial.mcap
"""

import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def main(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        print(f"profile={header.profile!r} library={header.library!r}")
        count = 0
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            count += 1
            print(f"{channel.topic} [{schema.name}] seq={message.sequence} "
                  f"publish={message.publish_time} log={message.log_time}: {decoded}")
        for record in reader.iter_metadata():
            print(f"metadata {record.name}: {dict(record.metadata)}")
        for attachment in reader.iter_attachments():
            print(f"attachment {attachment.name} ({attachment.media_type}, {len(attachment.data)} bytes)")
    if count == 0:
        sys.exit("no messages decoded")
    print(f"{count} messages decoded")


if __name__ == "__main__":
    main(sys.argv[1])
