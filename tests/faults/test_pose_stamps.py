"""The small tables ingest writes do not depend on the order their rows came in (issue 17, item 4).

Properties over the Collector both sources feed: any permutation of the rows, with identical repeats, gives
the same poses_fused and gnss tables; a pose stamp repeated with other values fails with the same line in
every order.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from schemas.errors import InputDataError
from stages.ingest.collect import Collector
from stages.ingest.config import FolderSource, IngestConfig

N = 12
T0 = 1_741_000_000_000_000_000
_rng = np.random.default_rng(7)
POSES = [(T0 + i * 100_000_000, *map(float, _rng.normal(size=3)), 0.0, 0.0, 0.0, 1.0) for i in range(N)]
FIXES = [(T0 + i * 200_000_000, -28.51 + 1e-6 * i, -50.88, 950.0, 2, 1, [0.0004] * 9, 2) for i in range(N)]


def _ingest(poses: list[tuple], fixes: list[tuple]) -> dict:
    """Feed the rows in the order given; the tables and the report ``finish`` yields."""
    col = Collector(IngestConfig(source=FolderSource()))
    col.role("poses", "poses.csv", "csv")
    col.role("gnss", "gnss.csv", "csv")
    for row in poses:
        col.add_row("poses_fused", "poses", row[0], row[1:])
    for row in fixes:
        col.add_row("gnss", "gnss", row[0], row[1:])
    return dict(col.finish(["rec"]))


REFERENCE = _ingest(POSES, FIXES)


@pytest.mark.fault(item=4, case="pose and GNSS rows in any order, with identical repeats -> the same tables (property)")
@given(order=st.permutations(range(N)), repeats=st.lists(st.integers(0, N - 1), max_size=6))
def test_tables_do_not_depend_on_row_order(order, repeats):
    poses = [POSES[i] for i in order] + [POSES[i] for i in repeats]
    fixes = [FIXES[i] for i in reversed(order)] + [FIXES[i] for i in repeats]
    out = _ingest(poses, fixes)
    assert out["poses_fused"].equals(REFERENCE["poses_fused"])
    assert out["gnss"].equals(REFERENCE["gnss"])
    dropped = out["ingest_report"]["topics"]["poses"]["dropped"]
    assert dropped == ({"duplicate_stamp": len(repeats)} if repeats else {})


@pytest.mark.fault(item=4, case="a pose stamp repeated with other values, anywhere -> the same one-line error (property)")
@given(order=st.permutations(range(N + 1)))
def test_conflicting_pose_fails_in_every_order(order):
    other = (POSES[3][0], POSES[3][1] + 0.5, *POSES[3][2:])
    rows = [(POSES + [other])[i] for i in order]
    with pytest.raises(InputDataError) as err:
        _ingest(rows, FIXES)
    line = str(err.value)
    assert "\n" not in line
    assert line.startswith(f"poses.csv: 2 pose rows have stamp {POSES[3][0]} ns with different values")
    assert f"({POSES[3][1]:.6g}, " in line and f"({other[1]:.6g}, " in line


@pytest.mark.fault(item=4, case="a GNSS stamp repeated with other values -> one kept by value, counted (property)")
@given(order=st.permutations(range(N + 1)))
def test_conflicting_fix_is_resolved_by_value(order):
    other = (FIXES[5][0], FIXES[5][1] + 1e-5, *FIXES[5][2:])
    out = _ingest(POSES, [(FIXES + [other])[i] for i in order])
    lat = out["gnss"]["latitude_deg"].to_pylist()
    # the rule: of the rows sharing a stamp, the first in order of their values' text is kept
    assert lat[5] == min((FIXES[5], other), key=lambda r: repr(r[1:]))[1]
    assert out["ingest_report"]["topics"]["gnss"]["dropped"] == {"conflicting_duplicate_stamp": 1}
