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


def blueprint_views(path) -> dict[str, tuple[str, str]]:
    """The views of the recording's blueprint: display name -> (view class, origin)."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    views: dict[str, tuple[str, str]] = {}
    for store in reader.blueprints():
        for chunk in reader.stream(store=store).to_chunks():
            b = chunk.to_record_batch()
            if "ViewBlueprint:display_name" in b.schema.names:
                for name, kind, origin in zip(
                    b.column("ViewBlueprint:display_name").to_pylist(),
                    b.column("ViewBlueprint:class_identifier").to_pylist(),
                    b.column("ViewBlueprint:space_origin").to_pylist(),
                    strict=True,
                ):
                    views[name[0]] = (kind[0], origin[0])
    return views


def assert_laid_out(rrd) -> None:
    """The recording opens laid out for a person: workspace (metres) and configuration space
    (degrees) in views of their own, the joints and the metrics as time series."""
    views = blueprint_views(rrd)
    assert views["workspace (m)"] == ("3D", "world"), views
    assert views["configuration space (deg)"] == ("3D", "cspace")
    assert views["joint angles along the motion (deg)"] == ("TimeSeries", "joints")
    assert views["each change: ms and iterations to its first valid path"][0] == "TimeSeries"
    assert views["log10 activity on the q1 slice"][0] == "Tensor"
