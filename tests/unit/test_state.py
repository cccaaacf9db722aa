"""pycrush.state: the id -> row lookups every contact read makes."""
import numpy as np
import pytest

from pycrush.state import ParticleState, positions_in_sorted


def _binary_search(sorted_ids, values):
    k = np.minimum(np.searchsorted(sorted_ids, values), len(sorted_ids) - 1)
    found = sorted_ids[k] == values
    return np.where(found, k, 0), found


@pytest.mark.parametrize("n, spread, queries", [(5000, 2, 40000), (5000, 2, 10),
                                                (300, 1000, 5000), (1, 1, 100)])
def test_the_table_lookup_gives_what_a_binary_search_gives(n, spread, queries):
    """Dense ids (a table), sparse ids and few queries (binary search): the same positions
    and the same 'not there', for ids inside, between and outside the state's."""
    rng = np.random.default_rng(3)
    ids = np.unique(rng.integers(1, spread * n + 1, n))
    values = rng.integers(-5, spread * n + 50, queries)
    k, found = positions_in_sorted(ids, values)
    k_ref, found_ref = _binary_search(ids, values)
    assert np.array_equal(found, found_ref) and np.array_equal(k, k_ref)
    assert found.any() or len(ids) == 1


def test_rows_of_a_read_only_state_keep_their_table_and_name_a_missing_id():
    ids = np.arange(10, 2010, 2)
    p = ParticleState(ids, np.zeros((len(ids), 3)), np.zeros((len(ids), 3)), np.zeros((len(ids), 3)),
                      np.ones(len(ids)), np.ones(len(ids)), np.zeros(len(ids), np.int64),
                      np.zeros(len(ids), np.int64), np.zeros(len(ids)), np.zeros(len(ids), np.int64))
    p.id.flags.writeable = False
    query = np.tile(ids[::-3], 3)
    assert np.array_equal(p.rows(query), (query - 10) // 2)
    table = p.__dict__["_row_table"]
    assert np.array_equal(p.rows(query[:100]), (query[:100] - 10) // 2)
    assert p.__dict__["_row_table"] is table                 # (kept, not built again)
    with pytest.raises(KeyError, match="particle id 11 "):
        p.rows(np.concatenate([query, [11]]))
