"""The run log: rows written off the event loop, a bounded queue that drops and counts."""

from __future__ import annotations

import csv
import threading
from pathlib import Path

from usv_companion.daemon import CSV_COLUMNS, RunLog


def row(i: float) -> tuple[float, ...]:
    n = len(CSV_COLUMNS)
    return (i, *([0.5] * (n - 3)), 1.8e9 + i, 0.012)


def test_rows_are_written_in_order_with_wall_time_to_the_microsecond(tmp_path: Path) -> None:
    log = RunLog(str(tmp_path / "run.csv"))
    for i in range(100):
        assert log.write(row(float(i)))
    log.close()
    with open(tmp_path / "run.csv", encoding="utf-8") as fh:
        lines = list(csv.reader(fh))
    assert tuple(lines[0]) == CSV_COLUMNS
    assert [float(r[0]) for r in lines[1:]] == [float(i) for i in range(100)]
    assert lines[-1][-2] == "1800000099.000000"
    assert log.rows == 100 and log.written == 100 and log.dropped == 0


def test_a_stalled_disk_drops_rows_beyond_the_bound_and_counts_them(tmp_path: Path) -> None:
    log = RunLog(str(tmp_path / "run.csv"), max_pending=10)
    release = threading.Event()
    entered = threading.Event()
    real = log._writer

    class Stalled:
        def writerow(self, values):  # type: ignore[no-untyped-def]
            entered.set()
            assert release.wait(10.0)
            return real.writerow(values)

    log._writer = Stalled()  # type: ignore[assignment]
    accepted = [log.write(row(float(i))) for i in range(50)]  # never blocks
    assert entered.wait(10.0)
    assert accepted[:10] == [True] * 10
    assert not any(accepted[10:])
    assert log.rows == 10 and log.dropped == 40
    release.set()
    log.close(timeout=10.0)
    assert log.written == 10
    with open(tmp_path / "run.csv", encoding="utf-8") as fh:
        assert len(fh.readlines()) == 1 + 10
