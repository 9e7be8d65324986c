"""The rows of the batch topics as per-step messages, and a bag copy that has them.

A run records the ground truth and the loop status in batches of K steps
(``/maglev/state_batch``, ``/maglev/loop_status_batch``: maglev_sim.step_batch). A plot
takes one value per message, so the viewers get the rows as the per-step ``PlantState`` /
``LoopStatus`` messages of ``/maglev/state`` and ``/maglev/loop_status``: :class:`StepRows`
serialises them (used by the live Foxglove bridge and by ``scripts/view_bag.py``), and
:func:`unbatch_bag` writes a copy of a bag with them in place of the batches, for tools
that open the file themselves (PlotJuggler, ``ros2 bag play`` into per-step consumers).
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from maglev_sim import topics


class StepRows:
    """Batch messages (PlantStateBatch, LoopStatusBatch CDR) -> the per-step PlantState /
    LoopStatus CDR messages of their rows (maglev_sim.loop_messages, the project's one
    serializer; a plot in Foxglove or PlotJuggler takes one value per message)."""

    def __init__(self) -> None:
        from maglev_sim.loop_messages import LoopMessages

        self.messages = LoopMessages()
        self.store = self.messages.typestore
        self._encode = {topics.STATE: self.messages.plant_state, topics.LOOP_STATUS: self.messages.loop_status}

    def rows(self, topic: str, data: bytes | memoryview) -> list[tuple[int, bytes]]:
        """[(stamp [ns], CDR of the per-step message)] of batch topic ``topic``'s message ``data``.
        Raises ValueError if the batch does not decode or its lengths do not fit its rows."""
        from maglev_sim.step_batch import rows_reader

        per_step = topics.BATCHED[topic]
        try:
            msg = self.store.deserialize_cdr(bytes(data), topics.TOPIC_TYPES[topic])
        except Exception as exc:  # noqa: BLE001 - any decoding failure is the same bad input
            raise ValueError(f"{topic}: not a readable {topics.TOPIC_TYPES[topic]} ({exc})") from None
        cols = rows_reader(topic)(msg)
        encode = self._encode[per_step]
        names = [n for n in cols if not n.startswith("header.") and n != "step"]
        out = []
        for r in range(len(cols["step"])):
            sec, ns = int(cols["header.stamp.sec"][r]), int(cols["header.stamp.nanosec"][r])
            values = {}
            for n in names:
                v = cols[n][r]
                values[n] = v if isinstance(v, np.ndarray) else v.item()
            out.append((sec * 1_000_000_000 + ns, encode(int(cols["step"][r]), sec, ns, values,
                                                         str(cols["header.frame_id"][r]))))
        return out


def unbatch_bag(src: str | Path, dst: str | Path, progress: Callable[[int, int], None] | None = None
                ) -> tuple[dict[str, int], list[str]]:
    """Copy bag ``src`` (a run directory, a rosbag2 directory or an .mcap file:
    ``bag_reader.resolve_bag``) to the new rosbag2 directory ``dst`` with every batch replaced
    by its per-step messages (same CDR bytes for every other topic, same log times). Returns
    the message count per topic written and the warnings of reading ``src`` (a cut file).
    Raises BagError (not a bag of this project), FileExistsError (``dst`` exists) or
    ValueError (``dst`` is the source or inside it, checked before anything is read or
    written; a batch whose lengths do not fit its rows)."""
    from .bag_reader import raw_messages, resolve_bag
    from .bag_writer import RunBagWriter

    dst = Path(dst)
    bag = resolve_bag(src)
    _check_outside(Path(src), bag, dst)
    if dst.exists():
        raise FileExistsError(f"{dst} exists already: not overwriting (expected a new directory)")
    msgs, warnings = raw_messages(bag)
    rows = StepRows()
    present = {m.topic for m in msgs}
    out_topics = [t for t in topics.READABLE_TOPIC_TYPES
                  if (t in present and t not in topics.BATCHED)
                  or any(topics.BATCHED[b] == t for b in present if b in topics.BATCHED)]
    counts = {t: 0 for t in out_topics}
    expanded = []
    for i, m in enumerate(msgs):
        if m.topic in topics.BATCHED:
            per_step = topics.BATCHED[m.topic]
            expanded.extend((t, per_step, data) for t, data in rows.rows(m.topic, m.data))
        else:
            expanded.append((m.log_time, m.topic, m.data))
        if progress and i % 1000 == 0:
            progress(i, len(msgs))
    expanded.sort(key=lambda x: x[0])
    with RunBagWriter(dst, topics=out_topics) as w:
        for t, topic, data in expanded:
            w.write_raw(topic, data, t)
            counts[topic] += 1
    return counts, warnings


def _check_outside(given: Path, bag: Path, dst: Path) -> None:
    """ValueError if ``dst`` is the source or lies inside it: the path given (a run directory
    or a bag directory), the bag it resolves to, or, for an .mcap file, the rosbag2 directory
    (with metadata.yaml) that holds it. A copy written there would become part of what it
    copies."""
    import os

    target = Path(os.path.realpath(dst))
    sources = [given, bag] if given.is_dir() else [bag]
    if bag.is_file() and (bag.parent / "metadata.yaml").exists():
        sources.append(bag.parent)
    for source in sources:
        root = Path(os.path.realpath(source))
        if target == root or root in target.parents:
            what = "is the source" if target == root else f"lies inside the source {source}"
            raise ValueError(f"OUT_DIR {dst} {what}: expected a new directory outside the bag it copies")
