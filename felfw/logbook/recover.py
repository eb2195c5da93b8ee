"""Rewrite a cut-short log (killed logger, power cut) as a complete MCAP file: every message
up to the last complete chunk, with summary, indexes and footer, so that indexed readers
(Foxglove, ``mcap info``) open it like any other log. Schemas, channels, metadata and
attachments are copied as they are; the source file is never modified.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.writer import CompressionType, IndexType, Writer

from felfw.errors import UserError
from felfw.logbook.reader import iter_records

def recover(src: str | os.PathLike, dst: str | os.PathLike) -> dict[str, Any]:
    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise UserError(f"{dst}: write the recovered log to another file than {src}")
    if not dst.parent.is_dir():
        raise UserError(f"{dst}: folder {dst.parent} does not exist")
    tmp = dst.with_name(dst.name + ".part")
    messages = 0
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    with open(tmp, "wb") as out:
        writer: Writer | None = None
        records = iter_records(src)
        while True:
            try:
                record = next(records)
            except StopIteration as done:
                report = done.value
                break
            if writer is None:
                if not isinstance(record, Header):
                    raise UserError(f"{src}: the file does not start with an MCAP header record")
                writer = Writer(out, compression=CompressionType.ZSTD, index_types=IndexType.ALL)
                writer.start(profile=record.profile, library=record.library)
                continue
            if isinstance(record, Schema):
                if record.id not in schema_ids:
                    schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
            elif isinstance(record, Channel):
                if record.id not in channel_ids:
                    channel_ids[record.id] = writer.register_channel(
                        record.topic, record.message_encoding, schema_ids.get(record.schema_id, 0),
                        dict(record.metadata))
            elif isinstance(record, Message):
                cid = channel_ids.get(record.channel_id)
                if cid is not None:
                    writer.add_message(cid, record.log_time, record.data, record.publish_time, record.sequence)
                    messages += 1
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
            elif isinstance(record, Attachment):
                writer.add_attachment(record.create_time, record.log_time, record.name, record.media_type, record.data)
        if writer is None:
            raise UserError(f"{src}: no MCAP header: nothing to recover")
        writer.finish()
    tmp.replace(dst)
    return {"source": str(src), "out": str(dst), "source_complete": report.complete,
            "unread_bytes": report.unread_bytes, "chunks_read": report.chunks,
            "corrupt_chunks": report.corrupt_chunks, "messages": messages}
