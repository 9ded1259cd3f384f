"""Rewrites an MCAP file without compression: once in chunks, once without chunks."""
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

source, out_dir = Path(sys.argv[1]), Path(sys.argv[2])
for name, chunked in [("tiny-uncompressed.mcap", True), ("tiny-unchunked.mcap", False)]:
    with source.open("rb") as f, (out_dir / name).open("wb") as out:
        reader = make_reader(f)
        header = reader.get_header()
        writer = Writer(out, compression=CompressionType.NONE, use_chunking=chunked, chunk_size=4096)
        writer.start(profile=header.profile, library=header.library)
        schema_ids, channel_ids = {}, {}
        summary = reader.get_summary()
        for schema in summary.schemas.values():
            schema_ids[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
        for channel in summary.channels.values():
            channel_ids[channel.id] = writer.register_channel(
                channel.topic, channel.message_encoding, schema_ids.get(channel.schema_id, 0), channel.metadata
            )
        for _, channel, message in reader.iter_messages(log_time_order=False):
            writer.add_message(channel_ids[channel.id], message.log_time, message.data, message.publish_time, message.sequence)
        for metadata in reader.iter_metadata():
            writer.add_metadata(metadata.name, metadata.metadata)
        for attachment in reader.iter_attachments():
            writer.add_attachment(attachment.create_time, attachment.log_time, attachment.name, attachment.media_type, attachment.data)
        writer.finish()
