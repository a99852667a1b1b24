import numpy as np

from mcq.core.q_table import QTable, dense_bytes, initial_value


def test_initial_values_are_uniform_in_range_and_pure():
    key = np.uint64(12345)
    vals = np.array([initial_value(key, s, a, 0.0, 2.0) for s in range(2000) for a in range(3)])
    assert vals.min() >= 0.0 and vals.max() < 2.0
    assert abs(vals.mean() - 1.0) < 0.05
    assert initial_value(key, 7, 1, 0.0, 2.0) == initial_value(key, 7, 1, 0.0, 2.0)
    assert initial_value(key, 7, 1, 0.0, 2.0) != initial_value(np.uint64(12346), 7, 1, 0.0, 2.0)


def test_dense_and_sparse_hold_the_same_values_whatever_the_visit_order():
    key = np.uint64(99)
    n = 5000
    dense = QTable(n, True, key, 0.0, 2.0)
    sparse_a = QTable(n, False, key, 0.0, 2.0)
    sparse_b = QTable(n, False, key, 0.0, 2.0)
    order = np.random.default_rng(1).permutation(n)
    for s in range(n):  # enough inserts to make the sparse tables grow several times
        sparse_a.slot(s)
    for s in order:
        sparse_b.slot(int(s))
    for s in order[:300]:
        dense.slot(int(s))
    for s in range(0, n, 7):
        row = dense.values[dense.slot(s)]
        assert row.tobytes() == sparse_a.values[sparse_a.slot(s)].tobytes()
        assert row.tobytes() == sparse_b.values[sparse_b.slot(s)].tobytes()
    assert sparse_a.states_visited == sparse_b.states_visited == n
    assert sparse_a.data().equals(sparse_b.data())
    sparse_c = QTable(n, False, key, 0.0, 2.0)
    for s in dense.data().states[::-1]:
        sparse_c.slot(int(s))
    assert sparse_c.data().equals(dense.data())


def test_growth_keeps_learned_values():
    t = QTable(10**9, False, np.uint64(5), 0.0, 2.0)
    t.values[t.slot(42), 1] = -7.5
    for s in range(3000):
        t.slot(s * 1000 + 1)
    assert t.values[t.slot(42), 1] == -7.5
    assert t.keys.size >= 2 * t.states_visited


def test_export_sorts_states_and_dense_keeps_unvisited_rows():
    t = QTable(50, True, np.uint64(1), 0.0, 2.0)
    for s in (30, 4, 17):
        t.slot(s)
    d = t.data()
    assert d.states.tolist() == [4, 17, 30]
    assert d.full.shape == (50, 3) and d.dense
    assert dense_bytes(50) == 50 * 3 * 8
