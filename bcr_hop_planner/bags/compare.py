"""Compare two bags topic by topic, message by message, field by field.

Comparison (:func:`compare_bags`) is topic by topic, message by message in log order, field by
field over the numbers of the decoded message (header stamps included); identical bytes are a
fast path with deviation 0. Strings, sizes and message counts must match exactly, otherwise the
deviation is infinite.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, is_dataclass
import math
from typing import Any, Iterable, Optional, Sequence

import numpy as np

from bcr_hop_planner.bags.bag import Bag, BagMessage, decode, ROLE_OUTPUT
from bcr_hop_planner.exceptions import BagError

# Not compared by default: /diagnostics carries wall-clock timing (IK time per tick).
DEFAULT_UNCOMPARED = ('/diagnostics',)


def flatten(message: Any, prefix: str = '') -> dict[str, Any]:
    """Flatten a decoded message into ``{'field.sub[3]': value}``.

    Numbers (and bools) become floats, strings stay strings; a sequence also records its
    length under ``'field.__len__'`` so that a size change is a mismatch.
    """
    out: dict[str, Any] = {}
    _flatten_into(message, prefix, out)
    return out


def _flatten_into(value: Any, path: str, out: dict[str, Any]) -> None:
    if is_dataclass(value):
        for f in fields(value):
            if f.name == '__msgtype__':
                continue
            _flatten_into(getattr(value, f.name), f'{path}.{f.name}' if path else f.name, out)
    elif isinstance(value, np.ndarray):
        out[f'{path}.__len__'] = float(value.size)
        for index, item in enumerate(value.reshape(-1).tolist()):
            out[f'{path}[{index}]'] = float(item)
    elif isinstance(value, (list, tuple)):
        out[f'{path}.__len__'] = float(len(value))
        for index, item in enumerate(value):
            _flatten_into(item, f'{path}[{index}]', out)
    elif isinstance(value, str):
        out[path] = value
    elif isinstance(value, (bytes, bytearray)):
        out[f'{path}.__len__'] = float(len(value))
        for index, item in enumerate(value):
            out[f'{path}[{index}]'] = float(item)
    else:
        out[path] = float(value)


def message_deviation(expected: Any, actual: Any) -> tuple[float, str]:
    """Return the largest field deviation between two decoded messages and its field path.

    A number differing by d gives d (NaN vs NaN counts as equal, NaN vs a number as inf); a
    differing string, a missing field or a size change gives inf.
    """
    a, b = flatten(expected), flatten(actual)
    worst, where = 0.0, ''
    for key in sorted(set(a) | set(b)):
        if key not in a or key not in b:
            deviation = math.inf
        else:
            x, y = a[key], b[key]
            if isinstance(x, str) or isinstance(y, str):
                deviation = 0.0 if x == y else math.inf
            elif math.isnan(x) and math.isnan(y):
                deviation = 0.0
            elif math.isnan(x) or math.isnan(y):
                deviation = math.inf
            else:
                deviation = abs(x - y)
        if deviation > worst:
            worst, where = deviation, key
    return worst, where


@dataclass(frozen=True)
class TopicDeviation:
    """Result of comparing one topic.

    Attributes:
        topic: Topic name.
        expected_count: Messages in the reference bag.
        actual_count: Messages in the bag under test.
        max_deviation: Largest field deviation over the compared messages (inf on a count,
            size or string mismatch) [the field's unit].
        field: Field path of the largest deviation ('' when all equal).
        index: Index of the message where it occurs (-1 when all equal).
        identical: Number of messages whose bytes are identical.
    """

    topic: str
    expected_count: int
    actual_count: int
    max_deviation: float
    field: str
    index: int
    identical: int


@dataclass(frozen=True)
class Comparison:
    """Topic-by-topic comparison of two bags.

    Attributes:
        topics: One row per compared topic.
        tolerance: Largest accepted deviation.
    """

    topics: tuple[TopicDeviation, ...]
    tolerance: float

    @property
    def max_deviation(self) -> float:
        """Largest deviation over every topic (0 when there is none)."""
        return max((row.max_deviation for row in self.topics), default=0.0)

    @property
    def ok(self) -> bool:
        """Whether every topic is within the tolerance (and at least one was compared)."""
        return bool(self.topics) and self.max_deviation <= self.tolerance

    def failing(self) -> list[TopicDeviation]:
        """Rows beyond the tolerance."""
        return [row for row in self.topics if not row.max_deviation <= self.tolerance]

    def format_table(self) -> str:
        """Return a plain-text table, one line per topic."""
        lines = [f'{"topic":<16} {"expected":>8} {"actual":>8} {"identical":>9} '
                 f'{"max deviation":>13}  at', '-' * 78]
        for row in self.topics:
            verdict = 'ok' if row.max_deviation <= self.tolerance else 'FAIL'
            where = f'#{row.index} {row.field}' if row.index >= 0 else ''
            lines.append(f'{row.topic:<16} {row.expected_count:>8} {row.actual_count:>8} '
                         f'{row.identical:>9} {row.max_deviation:>13.3g}  {where}  {verdict}')
        lines.append(f'largest deviation {self.max_deviation:.3g} '
                     f'(tolerance {self.tolerance:g}): {"PASS" if self.ok else "FAIL"}')
        return '\n'.join(lines)


def compare_topic(topic: str, expected: Sequence[BagMessage],
                  actual: Sequence[BagMessage]) -> TopicDeviation:
    """Compare two message lists of one topic, pairwise in order (see :func:`compare_bags`)."""
    worst, where, at, identical = 0.0, '', -1, 0
    if len(expected) != len(actual):
        worst, where, at = math.inf, '<message count>', min(len(expected), len(actual))
    for index, (x, y) in enumerate(zip(expected, actual)):
        if x.raw == y.raw:
            identical += 1
            continue
        deviation, path = message_deviation(decode(x.raw, x.msgtype), decode(y.raw, y.msgtype))
        if deviation > worst or (at < 0 and deviation == worst):
            worst, where, at = deviation, path, index
    return TopicDeviation(topic, len(expected), len(actual), worst, where, at, identical)


def compare_bags(expected: Bag, actual: Bag, topics: Optional[Iterable[str]] = None,
                 tolerance: float = 1e-6,
                 uncompared: Iterable[str] = DEFAULT_UNCOMPARED) -> Comparison:
    """Compare two bags topic by topic.

    Args:
        expected: Reference bag (e.g. the recording).
        actual: Bag under test (e.g. the replay's outputs).
        topics: Topics to compare (default: the reference's non-empty outputs except
            ``uncompared``).
        tolerance: Largest accepted field deviation, >= 0 [the field's unit].
        uncompared: Topics left out of the default selection.

    Returns:
        The comparison; ``.ok`` says whether it passes.

    Raises:
        BagError: Negative or NaN tolerance, or no topic to compare.
    """
    tolerance = float(tolerance)
    if not tolerance >= 0.0:
        raise BagError(f'tolerance must be >= 0, got {tolerance=}')
    if topics is None:
        skip = set(uncompared)
        topics = [name for name, spec in expected.topics.items()
                  if spec.role == ROLE_OUTPUT and name not in skip and expected.count(name)]
    topics = list(topics)
    if not topics:
        raise BagError(f'no topic to compare in {expected.path}: {sorted(expected.topics)}')
    rows = tuple(compare_topic(name, expected.on(name), actual.on(name)) for name in topics)
    return Comparison(rows, tolerance)
