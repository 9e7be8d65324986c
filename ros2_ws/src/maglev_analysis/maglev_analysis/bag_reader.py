"""Open a recorded run (rosbag2 directory or bare .mcap) and decode it into numpy arrays.

``read_bag(path)`` returns a :class:`Bag`: per topic the log times [ns], the decoded
fields (see :mod:`.cdr_bulk`), the run configuration (the JSON of ``/maglev/run_config``)
and the warnings collected on the way (truncated file, missing metadata, messages that
needed the slow decoder). The ground truth and the loop status are recorded in batches of
K steps (``/maglev/state_batch``, ``/maglev/loop_status_batch``: maglev_sim.step_batch);
the reader gives their rows as the per-step topics ``/maglev/state`` and
``/maglev/loop_status``, one entry per step with the fields of PlantState / LoopStatus,
the same as for a bag recorded one message per step (which it reads too). Anything that is not a bag of this project raises
:class:`BagError` naming the file and what was expected.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .cdr_bulk import DecodedMessages, decode_messages
from .errors import BagError
from .mcap_scan import McapScan, scan_mcap, time_span_ns

from maglev_sim.recording import split_file_index  # noqa: E402  (rosbag2's names of a split bag's files)
from maglev_sim.step_batch import pad_ragged, rows_reader  # noqa: E402
from maglev_sim.topics import RUN_CONFIG as RUN_CONFIG_TOPIC  # noqa: E402  (topic names: one place)
from maglev_sim.topics import BATCHED, RUN_CONFIG_FORMAT, PER_STEP_TOPIC_TYPES  # noqa: E402,F401
from maglev_sim.topics import READABLE_TOPIC_TYPES as TOPIC_TYPES  # noqa: E402  (both bag formats)

from maglev_sim.topics import GUIDEWAY as GUIDEWAY_TOPIC, STATE as STATE_TOPIC  # noqa: E402
from maglev_sim.topics import CLOCK as CLOCK_TOPIC, DIAGNOSTICS as DIAGNOSTICS_TOPIC, EVENTS as EVENTS_TOPIC  # noqa: E402
from maglev_sim.topics import SENSORS as SENSORS_TOPIC  # noqa: E402

#: topics whose messages carry free text, so their layout varies message to message
VARIABLE_LAYOUT_TOPICS = frozenset({EVENTS_TOPIC, RUN_CONFIG_TOPIC})
#: topics read_bag does not decode (the nodes' health for live tools: nested statuses, no
#: numbers the analysis uses); raw_messages, the replay and unbatch_bag carry them as they are
UNDECODED_TOPICS = frozenset({DIAGNOSTICS_TOPIC})
#: topics whose arrays change length along a flexible guideway (the loaded spans, the beams
#: that carry a load): messages with other lengths than the first are expected there
GUIDEWAY_LAYOUT_TOPICS = frozenset({GUIDEWAY_TOPIC, STATE_TOPIC})
#: fields whose changing length is the expected reason (a flexible guideway run)
GUIDEWAY_RAGGED_FIELDS = ("loaded_spans", "modal_beams")
#: topics a windowed read takes whole whatever the window: the run's config and its events
#: (how the run ended, its faults, the loop's stops); they are a handful of messages
WHOLE_TOPICS = frozenset({RUN_CONFIG_TOPIC, EVENTS_TOPIC})
#: [s] how far past a window's end a windowed read takes the batch messages of a batched bag
#: (a batch's log time is its last row's; 50 steps are 0.05 s at 1 kHz): their rows are then
#: cut to the window exactly
BATCH_READ_PAST_S = 1.0


@dataclass
class TopicData:
    """All decoded messages of one topic."""

    topic: str
    msgtype: str
    log_time: np.ndarray                  # [ns] bag log time per message
    fields: dict[str, np.ndarray]
    n_bulk: int = 0
    n_fallback: int = 0

    def __len__(self) -> int:
        return len(self.log_time)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.fields[name]
        except KeyError:
            raise KeyError(f"{self.topic} ({self.msgtype}) has no field {name!r}; "
                           f"fields: {sorted(self.fields)}") from None

    def select(self, index: np.ndarray) -> "TopicData":
        """The messages at ``index`` (an integer or boolean array) as a new TopicData."""
        return TopicData(self.topic, self.msgtype, self.log_time[index],
                         {k: v[index] for k, v in self.fields.items()}, self.n_bulk, self.n_fallback)

    @property
    def stamp(self) -> np.ndarray:
        """header.stamp [s] (simulated time in lockstep runs); log time if no header."""
        if "header.stamp.sec" in self.fields:
            return self.fields["header.stamp.sec"].astype(np.float64) + \
                self.fields["header.stamp.nanosec"].astype(np.float64) * 1e-9
        return self.log_time.astype(np.float64) * 1e-9


@dataclass
class Bag:
    """A decoded run: topics, the run configuration, and what went wrong reading it."""

    path: Path
    files: list[Path]
    topics: dict[str, TopicData]
    run_config: dict[str, Any] | None
    warnings: list[str] = field(default_factory=list)
    complete: bool = True
    #: a windowed read (read_bag's ``window``): ``start_s`` / ``end_s`` [s] of log time, the
    #: messages in [start, end) (end None: to the end of the bag), ``bag_start_s`` /
    #: ``bag_end_s`` the first and last log time of the whole bag; None: the whole bag was read
    window: dict[str, Any] | None = None

    def topic(self, name: str) -> TopicData | None:
        return self.topics.get(name)


def resolve_bag(path: str | Path) -> Path:
    """The bag a tool reads for ``path`` (one resolver for every bag tool: analyze_bag.py,
    replay_bag.py, view_bag.py, unbatch_bag.py): a run directory of run_graph.py /
    simulate.py (params.yaml, summary.json, ``bag/``) gives its ``bag/``; a rosbag2 directory
    (metadata.yaml + *.mcap) and a bare .mcap file are themselves; a bag's metadata.yaml gives
    its directory. Raises BagError for a path that does not exist."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such file or directory (expected a run directory, a rosbag2 directory "
                       f"or an .mcap file)")
    if path.is_file() and path.name == "metadata.yaml":
        return path.parent
    if path.is_dir() and not (path / "metadata.yaml").exists() and (path / "bag").is_dir() \
            and not any(path.glob("*.mcap")):
        return path / "bag"   # a run directory: params.yaml, summary.json, bag/
    return path


def _bag_files(path: str | Path) -> tuple[list[Path], dict[str, int], list[str]]:
    """MCAP files of a bag (``path`` as :func:`resolve_bag` takes it), expected message
    counts from metadata.yaml, warnings; files that hold the same messages are refused
    (:func:`_check_duplicates`, which scans them when there are several)."""
    bag = resolve_bag(path)
    files, counts, warnings, listed = _listed_files(bag)
    if len(files) > 1:
        _check_duplicates(bag, [scan_mcap(f) for f in files], listed)
    return files, counts, warnings


def _bag_scan(path: str | Path, window_ns: tuple[int, int] | None = None
              ) -> tuple[Path, list[Path], list[McapScan], dict[str, int], list[str]]:
    """(the resolved bag, its files, their scans, the counts of metadata.yaml, warnings): the
    files of :func:`_bag_files`, each scanned once (only the messages with a log time in
    ``window_ns`` [ns], and the WHOLE_TOPICS, when it is given), the duplicates among them refused."""
    bag = resolve_bag(path)
    files, counts, warnings, listed = _listed_files(bag)
    scans = [scan_mcap(f, window_ns, WHOLE_TOPICS) for f in files]
    _check_duplicates(bag, scans, listed)
    return bag, files, scans, counts, warnings


def _listed_files(path: Path) -> tuple[list[Path], dict[str, int], list[str], bool]:
    """The files of the bag at ``path`` (resolved), the counts and warnings, and whether
    metadata.yaml listed the files. A rosbag2 directory is the files its metadata.yaml lists
    (as rosbag2 reads it: an .mcap file beside them that it does not list is not part of the
    bag, and is named in a warning); without metadata.yaml (a recorder that did not finish)
    it is every .mcap file in the directory, a split bag's ``<dir>_0.mcap``, ``<dir>_1.mcap``,
    ... in the order of their numbers (``_10`` after ``_9``). The flag is also true for such
    files when they are exactly ``<dir>_0`` .. ``<dir>_<N-1>``: one recording split in files
    (maglev_sim.recording), whose messages may share log times across a split."""
    warnings: list[str] = []
    counts: dict[str, int] = {}
    if path.is_file():
        return [path], counts, warnings, False
    meta_path = path / "metadata.yaml"
    files: list[Path] = []
    listed: list[str] = []
    if meta_path.exists():
        try:
            meta = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
            info = meta["rosbag2_bagfile_information"]
        except Exception as exc:  # noqa: BLE001 - any parse problem is the same user error
            raise BagError(f"{meta_path}: not a rosbag2 metadata file ({exc.__class__.__name__}: "
                           f"expected a mapping with 'rosbag2_bagfile_information')") from None
        storage = info.get("storage_identifier", "")
        if storage and storage != "mcap":
            raise BagError(f"{path}: storage '{storage}' — this analyser reads MCAP bags "
                           f"(record with --storage mcap, or convert with 'ros2 bag convert')")
        listed = info.get("relative_file_paths", []) or []
        for rel in listed:
            f = path / rel
            if f.exists():
                files.append(f)
            else:
                warnings.append(f"{path}: file {rel} listed in metadata.yaml is missing")
        for item in info.get("topics_with_message_count", []) or []:
            try:
                counts[item["topic_metadata"]["name"]] = int(item["message_count"])
            except (KeyError, TypeError, ValueError):
                pass
        if listed:
            known = {(path / rel).resolve() for rel in listed}
            extra = [f.name for f in sorted(path.glob("*.mcap")) if f.resolve() not in known]
            if extra:
                warnings.append(f"{path}: {', '.join(extra)} not listed in metadata.yaml: not part of this bag "
                                f"(a rosbag2 directory is the files its metadata.yaml lists); not read")
    else:
        warnings.append(f"{path}: no metadata.yaml (the recorder did not finish); reading the "
                        f".mcap files found in the directory")
    split = False
    if not files:
        files = sorted(path.glob("*.mcap"), key=lambda f: _split_key(path, f))
        split = len(files) > 1 and [split_file_index(path, f) for f in files] == list(range(len(files)))
    if not files:
        raise BagError(f"{path}: no .mcap file in the directory (expected a run directory with bag/, a "
                       f"rosbag2 directory with metadata.yaml and <name>_0.mcap, or an .mcap file)")
    return files, counts, warnings, split or (bool(files) and meta_path.exists() and bool(listed))


def _split_key(bag: Path, file: Path) -> tuple[int, str]:
    """Sort key of a bag's files without metadata.yaml: a split file by its number, others after, by name."""
    index = split_file_index(bag, file)
    return (index if index is not None else 2**62, file.name)


def _check_duplicates(path: Path, scans: list[McapScan], listed: bool) -> None:
    """Refuse files of one bag that hold the same messages: the same topic at the same log
    time with the same bytes (so the same step and stamp) in two files is one recording
    copied, and reading both would count every step twice; the same topic at the same log
    time with other bytes in two files without metadata.yaml is two recordings in one
    directory (files a metadata.yaml lists are only refused for the first: a bag split by
    size never holds a message twice, but two of its messages may share a log time). Raises
    BagError naming the files."""
    for a in range(len(scans)):
        for b in range(a + 1, len(scans)):
            same, other = _shared_messages(scans[a], scans[b])
            if not same and (listed or not other):
                continue
            names = f"{scans[a].path.name} and {scans[b].path.name}"
            where = ("metadata.yaml lists both (or they are numbered as one split recording)" if listed else
                     "there is no metadata.yaml to say which files are the bag")
            if same:
                n = sum(same.values())
                raise BagError(f"{path}: {names} hold the same {n} message(s) ({_per_topic(same)}; same topic, log "
                               f"time and bytes, i.e. the same steps): two copies of one recording, and {where}; "
                               f"expected one bag: keep one copy of the file (a rosbag2 directory is the files its "
                               f"metadata.yaml lists)")
            n = sum(other.values())
            raise BagError(f"{path}: {names} hold {n} different message(s) at the same log times on the same "
                           f"topics ({_per_topic(other)}): two recordings in one directory, and {where}; expected "
                           f"one bag per directory")


def _per_topic(counts: dict[str, int]) -> str:
    """'on 8 topics, /maglev/sensors 1000 of them': the topic with the most of them named."""
    top = max(sorted(counts), key=lambda t: (counts[t], t == SENSORS_TOPIC))
    return f"on {len(counts)} topic(s), {top} {counts[top]} of them"


def _shared_messages(a: McapScan, b: McapScan) -> tuple[dict[str, int], dict[str, int]]:
    """Per topic: how many messages of ``b`` have a message of ``a`` at the same log time
    with the same bytes, and how many have one there with other bytes only."""
    def by_topic(scan: McapScan) -> dict[str, list[int]]:
        out: dict[str, list[int]] = {}
        for cid, ch in scan.channels.items():
            if len(scan.positions.get(cid, ())):
                out.setdefault(ch.topic, []).append(cid)
        return out

    same: dict[str, int] = {}
    other: dict[str, int] = {}
    ta, tb = by_topic(a), by_topic(b)
    for topic in ta.keys() & tb.keys():
        for ca in ta[topic]:
            for cb in tb[topic]:
                la, lb = a.log_times[ca], b.log_times[cb]
                if la.min() > lb.max() or lb.min() > la.max():   # a split bag's files: one after the other
                    continue
                common = np.intersect1d(la, lb)
                if not len(common):
                    continue
                payloads: dict[int, set[bytes]] = {}
                for i in np.flatnonzero(np.isin(a.log_times[ca], common)):
                    payloads.setdefault(int(a.log_times[ca][i]), set()).add(bytes(a.payload(ca, int(i))))
                for i in np.flatnonzero(np.isin(b.log_times[cb], common)):
                    hit = bytes(b.payload(cb, int(i))) in payloads[int(b.log_times[cb][i])]
                    counter = same if hit else other
                    counter[topic] = counter.get(topic, 0) + 1
    return same, other


def _typestore(scans: list[McapScan]):
    """Typestore with the bag's own ros2msg schemas, then the repository's and std types."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types: dict[str, Any] = {}
    for scan in scans:
        for schema in scan.schemas.values():
            if schema.encoding == "ros2msg" and schema.name not in types:   # a split bag: each file has them all
                try:
                    types.update(get_types_from_msg(schema.data.decode("utf-8"), schema.name))
                except Exception as exc:  # noqa: BLE001
                    raise BagError(f"{scan.path}: schema {schema.name} is not a valid ros2msg "
                                   f"definition ({exc})") from None
    from maglev_sim.msg_types import maglev_types
    for name, definition in maglev_types().items():
        types.setdefault(name, definition)
    store.register(types)
    return store


def bag_time_span(path: str | Path) -> tuple[float, float]:
    """(first, last) log time [s] of a bag's messages (every file of a split bag): from each
    file's summary statistics, without reading a message; a file without them (its writer was
    killed) is scanned. Raises BagError for a bag without a message."""
    bag = resolve_bag(path)
    spans: list[tuple[int, int]] = []
    for f in _listed_files(bag)[0]:
        span = time_span_ns(f)
        if span is None:
            times = [t for t in scan_mcap(f).log_times.values() if len(t)]
            span = (min(int(t.min()) for t in times), max(int(t.max()) for t in times)) if times else None
        if span is not None:
            spans.append(span)
    if not spans:
        raise BagError(f"{bag}: no message in the bag (expected a recorded run)")
    return min(a for a, _ in spans) * 1e-9, max(b for _, b in spans) * 1e-9


def parse_window(text: str) -> tuple[float, float] | None:
    """``START:END`` [s] of log time (the run's simulated time) -> (start, end); either may be
    left out (``600:`` to the end, ``:60`` from the start: -inf / inf); ``all`` -> None (the
    whole bag). Raises BagError naming what is wrong and what is expected."""
    text = text.strip()
    if text.lower() == "all":
        return None
    what = (f"window {text!r}: expected START:END in seconds of bag time (e.g. 600:900, 600: to the end, "
            f":60 from the start) or 'all'")
    a, sep, b = text.partition(":")
    if not sep:
        raise BagError(what)
    try:
        start = float(a) if a.strip() else -math.inf
        end = float(b) if b.strip() else math.inf
    except ValueError:
        raise BagError(what) from None
    if math.isnan(start) or math.isnan(end) or start == math.inf or end == -math.inf:
        raise BagError(what)
    if not start < end:
        raise BagError(f"window {text!r}: START {start:g} s is not before END {end:g} s; expected START < END")
    return start, end


def check_window(window: tuple[float, float], span: tuple[float, float], bag: str | Path) -> dict[str, Any]:
    """The window [start, end) [s] against the bag's span [first, last] [s]: refused (BagError)
    when they do not meet; returns the Bag.window record (an open end given as -inf / inf is
    the bag's first log time / None)."""
    start, end = float(window[0]), float(window[1])
    first, last = span
    if not start < end or math.isnan(start) or math.isnan(end):
        raise BagError(f"window {start:g}:{end:g} s: expected START < END")
    if start > last or end <= first:
        raise BagError(f"window {_fmt_window(start, end)} is outside the bag {bag}: its messages span "
                       f"{first:.6g} s to {last:.6g} s; expected a window that meets that span")
    return {"start_s": max(start, first) if math.isinf(start) else start,
            "end_s": None if math.isinf(end) else end, "bag_start_s": first, "bag_end_s": last}


def _fmt_window(start: float, end: float) -> str:
    return f"[{'' if math.isinf(start) else f'{start:g}'}, {'end' if math.isinf(end) else f'{end:g}'}) s"


def read_bag(path: str | Path, topics: list[str] | None = None, bulk: bool = True,
             window: tuple[float, float] | None = None) -> Bag:
    """Read a run directory or .mcap file.

    Args:
        path: rosbag2 directory (metadata.yaml + *.mcap), its metadata.yaml, one .mcap, or a
            run directory of run_graph.py / simulate.py (its ``bag/`` is read).
        topics: only these topics (default: every topic of this project found).
        bulk: False decodes every message with rosbags (slow reference path).
        window: (start, end) [s] of log time (the run's simulated time): only the messages in
            [start, end) (ends may be -inf / inf), and every message of WHOLE_TOPICS; of a
            finished file only the chunks that meet the window are read (mcap_scan), so the
            memory is the window's, not the bag's. The Bag's ``window`` records it.
    Raises:
        BagError: not an MCAP bag, not CDR, or none of this project's topics in it; a window
            that does not meet the bag's span.
    """
    window_rec, window_ns, cut_ns = None, None, None
    if window is not None:
        window_rec = check_window(window, bag_time_span(path), resolve_bag(path))
        lo = -2**62 if math.isinf(window[0]) else int(round(float(window[0]) * 1e9))
        hi = 2**62 if math.isinf(window[1]) else int(round(float(window[1]) * 1e9))
        cut_ns = (lo, hi)
        window_ns = (lo, hi if hi == 2**62 else hi + int(BATCH_READ_PAST_S * 1e9))
    path, files, scans, counts, warnings = _bag_scan(path, window_ns)
    for scan in scans:
        warnings.extend(scan.warnings)
    found_topics = {ch.topic for s in scans for ch in s.channels.values()}
    if not found_topics & set(TOPIC_TYPES) - {CLOCK_TOPIC}:
        cut = [s for s in scans if not s.complete]
        if cut and not found_topics:
            raise BagError(f"{cut[0].path}: an MCAP file cut short after "
                           f"{cut[0].path.stat().st_size} bytes, before any topic was written "
                           f"completely: nothing to analyse")
        raise BagError(f"{files[0] if len(files) == 1 else path}: an MCAP file, but not a bag of "
                       f"this project: none of its topics {sorted(found_topics) or '(none)'} is "
                       f"one of {sorted(set(TOPIC_TYPES) - {CLOCK_TOPIC})}")
    store = _typestore(scans)
    parts: dict[str, list[tuple[np.ndarray, DecodedMessages, str]]] = {}
    batches: dict[str, list[tuple[McapScan, int]]] = {}
    wrong_type: list[str] = []
    wanted = None if topics is None else set(topics) | {b for b, per_step in BATCHED.items() if per_step in topics}
    for scan in scans:
        for cid, ch in scan.channels.items():
            if wanted is not None and ch.topic not in wanted:
                continue
            if ch.topic not in TOPIC_TYPES or ch.topic in UNDECODED_TOPICS:
                continue
            schema = scan.schemas.get(ch.schema_id)
            msgtype = schema.name if schema else TOPIC_TYPES[ch.topic]
            if msgtype != TOPIC_TYPES[ch.topic]:
                wrong_type.append(f"topic {ch.topic} has type {msgtype}, expected {TOPIC_TYPES[ch.topic]}")
                warnings.append(f"{scan.path}: {wrong_type[-1]}; skipped")
                continue
            if ch.message_encoding != "cdr":
                raise BagError(f"{scan.path}: topic {ch.topic} is encoded as "
                               f"{ch.message_encoding!r}, expected 'cdr'")
            if ch.topic in BATCHED:
                batches.setdefault(ch.topic, []).append((scan, cid))
                continue
            decoded = decode_messages(scan, cid, store, msgtype, bulk=bulk)
            times = scan.log_times.get(cid, np.zeros(0, np.int64))
            if len(decoded.kept):
                times = times[decoded.kept]
            expected = ch.topic in VARIABLE_LAYOUT_TOPICS or (
                ch.topic in GUIDEWAY_LAYOUT_TOPICS and _guideway_ragged(decoded))
            for reason in decoded.fallback_reasons:
                # strings of events/config vary by nature, and so do the loaded spans of a flexible
                # guideway; only fixed-layout topics are worth a word
                if bulk and (not expected or "not decodable" in reason):
                    warnings.append(f"{scan.path}: {ch.topic}: {reason}")
            parts.setdefault(ch.topic, []).append((times, decoded, msgtype))
    if wrong_type and not parts:
        raise BagError(f"{files[0] if len(files) == 1 else path}: not a bag of this project's messages: "
                       + "; ".join(wrong_type))
    out: dict[str, TopicData] = {}
    for topic, items in parts.items():
        out[topic] = _merge(topic, items)
    n_batches: dict[str, int] = {}
    for topic, items in batches.items():
        per_step = BATCHED[topic]
        rows, n_batches[topic] = _unbatch(topic, items, store, warnings)
        if per_step in out:
            warnings.append(f"{path}: both {per_step} and {topic} recorded; {topic} ignored")
        elif rows is not None:
            out[per_step] = rows
    if cut_ns is not None:
        for topic, data in list(out.items()):
            keep = (data.log_time >= cut_ns[0]) & (data.log_time < cut_ns[1])
            if topic not in WHOLE_TOPICS and not keep.all():
                out[topic] = data.select(np.flatnonzero(keep))
        counts = {}   # metadata.yaml counts the whole bag
    for topic, expected in counts.items():
        got = n_batches.get(topic, 0) if topic in BATCHED else len(out[topic]) if topic in out else 0
        if topic in TOPIC_TYPES and topic not in UNDECODED_TOPICS and got < expected:
            warnings.append(f"{path}: {topic}: {got} message(s) read, metadata.yaml lists {expected}")
    run_config = _run_config(out.get(RUN_CONFIG_TOPIC), warnings, path)
    complete = all(s.complete for s in scans)
    return Bag(path, files, out, run_config, warnings, complete, window_rec)


def _unbatch(topic: str, items: list[tuple[McapScan, int]], store: Any,
             warnings: list[str]) -> tuple[TopicData | None, int]:
    """The rows of a batch topic's messages as the per-step TopicData, and how many batch
    messages were read. A message that does not decode, or whose lengths do not fit its
    rows, is skipped with a warning naming it."""
    msgtype = TOPIC_TYPES[topic]
    rows_of = rows_reader(topic)
    chunks: list[dict[str, Any]] = []
    for scan, cid in items:
        for i in range(len(scan.positions.get(cid, []))):
            try:
                chunks.append(rows_of(store.deserialize_cdr(bytes(scan.payload(cid, i)), msgtype)))
            except Exception as exc:  # noqa: BLE001 - a corrupt message is skipped, named
                warnings.append(f"{scan.path}: {topic} message {i}: not a readable {msgtype} "
                                f"({exc.__class__.__name__}: {exc}); its steps are missing")
    if not chunks:
        return None, 0
    fields: dict[str, np.ndarray] = {}
    for name in chunks[0]:
        if isinstance(chunks[0][name], list):   # ragged per row (loaded spans)
            dtype = np.uint32 if name == "loaded_spans" else np.float64
            fields[name] = pad_ragged([r for c in chunks for r in c[name]], dtype)
        else:
            fields[name] = np.concatenate([c[name] for c in chunks])
    log_time = fields["header.stamp.sec"].astype(np.int64) * 1_000_000_000 + fields["header.stamp.nanosec"]
    order = np.argsort(fields["step"], kind="stable")
    if np.any(order != np.arange(len(order))):
        log_time = log_time[order]
        fields = {k: v[order] for k, v in fields.items()}
    per_step = BATCHED[topic]
    return TopicData(per_step, PER_STEP_TOPIC_TYPES[per_step], log_time, fields, n_bulk=len(log_time)), len(chunks)


def _guideway_ragged(decoded: DecodedMessages) -> bool:
    """Whether the messages' layouts differ because a flexible guideway's loaded spans or
    loaded beams change (ragged, NaN-padded columns of those fields)."""
    for name in GUIDEWAY_RAGGED_FIELDS:
        col = decoded.fields.get(name)
        if col is not None and col.ndim == 2 and col.shape[1] and np.issubdtype(col.dtype, np.floating) \
                and np.isnan(col).any():
            return True
    return False


def _merge(topic: str, items: list[tuple[np.ndarray, DecodedMessages, str]]) -> TopicData:
    times = np.concatenate([t for t, _, _ in items])
    names = [n for _, d, _ in items for n in d.fields]
    fields: dict[str, np.ndarray] = {}
    for name in dict.fromkeys(names):
        cols = [d.fields[name] for _, d, _ in items if name in d.fields and len(d)]
        fields[name] = cols[0] if len(cols) == 1 else np.concatenate(cols)
    order = np.argsort(times, kind="stable")
    if np.any(order != np.arange(len(order))):
        times = times[order]
        fields = {k: v[order] for k, v in fields.items()}
    return TopicData(topic, items[0][2], times, fields,
                     sum(d.n_bulk for _, d, _ in items), sum(d.n_fallback for _, d, _ in items))


def _run_config(topic: TopicData | None, warnings: list[str], path: Path) -> dict[str, Any] | None:
    if topic is None or len(topic) == 0:
        warnings.append(f"{path}: no {RUN_CONFIG_TOPIC} message: the model prediction and the "
                        f"scenario are unknown")
        return None
    text = str(topic["data"][0])
    try:
        config = json.loads(text)
    except json.JSONDecodeError as exc:
        warnings.append(f"{path}: {RUN_CONFIG_TOPIC} is not JSON ({exc}); ignored")
        return None
    if not isinstance(config, dict) or config.get("format") != RUN_CONFIG_FORMAT:
        warnings.append(f"{path}: {RUN_CONFIG_TOPIC} format is "
                        f"{config.get('format') if isinstance(config, dict) else type(config).__name__!r}, "
                        f"expected {RUN_CONFIG_FORMAT!r}; used as far as it matches")
    return config if isinstance(config, dict) else None


@dataclass(frozen=True)
class RawMessage:
    """One recorded message as it was on the wire."""

    log_time: int        # [ns]
    topic: str
    msgtype: str
    data: bytes          # CDR, with its 4-byte encapsulation header


def raw_messages(path: str | Path, topics: list[str] | None = None) -> tuple[list[RawMessage], list[str]]:
    """Every message of the project's topics (or of ``topics``), in log-time order, undecoded.

    Returns the messages and the warnings (truncated file, missing metadata.yaml).
    Raises BagError for a path that is not a bag of this project.
    """
    path, files, scans, _, warnings = _bag_scan(path)
    out: list[RawMessage] = []
    wrong: list[str] = []
    for f, scan in zip(files, scans):
        warnings.extend(scan.warnings)
        if not scan.complete and not scan.positions:
            wrong.append(f"{f} was cut short after {f.stat().st_size} bytes, before any message was "
                         "written completely")
        for cid, ch in scan.channels.items():
            if ch.topic not in TOPIC_TYPES or (topics is not None and ch.topic not in topics):
                continue
            schema = scan.schemas.get(ch.schema_id)
            msgtype = schema.name if schema else TOPIC_TYPES[ch.topic]
            if msgtype != TOPIC_TYPES[ch.topic]:   # never republish foreign bytes on a project topic
                wrong.append(f"topic {ch.topic} has type {msgtype}, expected {TOPIC_TYPES[ch.topic]}")
                warnings.append(f"{f}: {wrong[-1]}; skipped")
                continue
            times = scan.log_times.get(cid, np.zeros(0, np.int64))
            for i in range(len(scan.positions.get(cid, []))):
                out.append(RawMessage(int(times[i]), ch.topic, msgtype, bytes(scan.payload(cid, i))))
    if not out:
        raise BagError(f"{path}: no messages of {'the topics ' + str(topics) if topics else 'this project'} "
                       f"in this bag" + (f" ({'; '.join(wrong)})" if wrong else ""))
    out.sort(key=lambda m: m.log_time)
    return out, warnings
