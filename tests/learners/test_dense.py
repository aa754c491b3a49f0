"""learners.maxq.dense.DenseTable: a dict's behaviour over a fixed key range."""

from __future__ import annotations

import pytest

from learners.maxq.dense import DenseModel, DenseTable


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


def test_a_dense_model_records_as_a_dict_does() -> None:
    model, reference = DenseModel(8), {}
    for key, record in [(5, ((1, 2), 0.9)), (2, ((3,), 0.5)), (5, ((4,), 0.8)), (0, ((), 1.0))]:
        if key == 2:
            model[key] = record  # the dict interface
        else:
            model.put(key, record)  # what the compiled step calls
        reference[key] = record
    # First-record order, a record replaced in place: planning sweeps in the dict's order.
    assert model.items() == list(reference.items())
    assert model.keys() == [5, 2, 0] and len(model) == 3 and model
    assert model == reference and model.get(5) == ((4,), 0.8) and model.get(7) is None
    assert 2 in model and 7 not in model and model[0] == ((), 1.0)
    with pytest.raises(KeyError):
        model[7]
    with pytest.raises(KeyError, match=r"outside this dense model's range 0\.\.7"):
        model[8] = ((), 1.0)
    model.clear()
    assert not model and model.items() == [] and model.get(5) is None


def test_navigation_records_its_model_densely() -> None:
    from dispatchers import make
    from fms.run import simulate
    from fms.scenario import load_scenario

    learner = make("selfish-hrl-v0")
    simulate(load_scenario("paper"), learner, seed=1, horizon_s=300.0)
    agent = learner.agents[0]  # type: ignore[attr-defined]
    model, tables = agent.tables.model, agent.tables.c
    dense = [i for i, table in enumerate(tables) if isinstance(table, DenseTable)]
    assert dense and all(isinstance(model[i], DenseModel) for i in dense)
    assert all(isinstance(model[i], dict) for i in range(len(tables)) if i not in dense)
    assert sum(len(model[i]) for i in dense) > 100
