"""learners.maxq.dense.DenseTable: a dict's behaviour over a fixed key range."""

from __future__ import annotations

import pytest

from learners.maxq.dense import DenseTable


def test_reads_and_writes_as_a_dict_does() -> None:
    table, plain = DenseTable(10), {}
    for key, value in [(7, 0.5), (2, -1.25), (7, 0.75), (0, 0.0), (9, -0.0)]:
        table[key] = value
        plain[key] = value
    assert table == plain and plain == dict(table.items())
    assert table.items() == list(plain.items())  # the order of first writes, as a dict keeps
    assert table.keys() == list(plain) and table.values() == list(plain.values())
    assert len(table) == 4 and bool(table) and 7 in table and 3 not in table
    assert table.get(3) is None and table.get(3, 0.0) == 0.0 and table.get(7) == 0.75
    assert table.get(-1) is None and table.get(10, 1.0) == 1.0  # outside the range: unseen
    assert str(table.get(9)) == "-0.0"  # the sign of a zero is kept
    with pytest.raises(KeyError):
        table[3]


def test_clear_and_update_as_a_dict_does() -> None:
    table = DenseTable(5)
    table.update([(4, 1.0), (1, 2.0)])
    table.clear()
    assert not table and table.items() == [] and table.get(4) is None
    assert table.slots[4] == 0.0  # an unseen entry reads 0.0 on the fast paths
    table.update(zip([3, 0], [5.0, 6.0], strict=True))
    assert table.items() == [(3, 5.0), (0, 6.0)]


def test_a_key_outside_the_range_is_refused_on_write() -> None:
    table = DenseTable(4)
    with pytest.raises(KeyError, match=r"outside this dense table's range 0\.\.3"):
        table[4] = 1.0
