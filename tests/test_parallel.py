"""Host-side work over worker processes (jaxsoft._parallel)."""

import pytest

from jaxsoft._parallel import default_workers, parallel_map


def _divide(a, b):
    return a / b


@pytest.mark.slow
def test_results_in_task_order_in_process_and_over_spawned_workers():
    tasks = [dict(a=float(i), b=2.0) for i in range(5)]
    seen = []
    assert parallel_map(_divide, tasks, workers=1, on_result=lambda i, v: seen.append(i)) == [0.0, 0.5, 1.0, 1.5, 2.0]
    assert seen == [0, 1, 2, 3, 4]
    seen.clear()
    assert parallel_map(_divide, tasks, workers=2, on_result=lambda i, v: seen.append((i, v))) == [0.0, 0.5, 1.0, 1.5, 2.0]
    assert sorted(seen) == [(i, i / 2.0) for i in range(5)]  # every result reported once, as it finished


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_task_is_named(workers):
    tasks = [dict(a=1.0, b=1.0), dict(a=1.0, b=0.0)]
    with pytest.raises(RuntimeError, match=r"rods: task 1 \(a, b\) failed: float division by zero"):
        parallel_map(_divide, tasks, workers=workers, desc="rods")


def test_worker_count_is_checked():
    assert default_workers() >= 1
    with pytest.raises(ValueError, match="workers must be >= 1"):
        parallel_map(_divide, [dict(a=1.0, b=1.0)], workers=0)
