"""Reading a Rerun recording back, entity by entity."""

from __future__ import annotations


def entities(path) -> dict[str, list]:
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def column(batches, name: str) -> list:
    return [v for b in batches if name in b.schema.names for v in b.column(name).to_pylist()]


def rows_with(batches, name: str, *timelines: str) -> list[tuple]:
    """(timeline values..., value) for every row that has the column, sorted by time."""
    out = []
    for b in batches:
        if name not in b.schema.names or not all(t in b.schema.names for t in timelines):
            continue
        cols = [_ticks(b.column(t)) for t in timelines] + [b.column(name).to_pylist()]
        out += list(zip(*cols, strict=True))
    return sorted(out, key=lambda r: r[:-1])


def _ticks(col) -> list[int]:
    """A timeline as integers (sequence numbers, or nanoseconds for times and durations)."""
    import pyarrow as pa

    if pa.types.is_timestamp(col.type) or pa.types.is_duration(col.type):
        col = col.cast(pa.int64())
    return col.to_pylist()
