"""The matrix's own marker: a fault case is collected with its item number and case text."""

from __future__ import annotations

import pytest

from pipeline.runs import check_run_name
from schemas.errors import PipelineError


@pytest.mark.fault(item=0, case="run name with a path separator ('../x') is refused")
def test_run_name_with_separator_is_refused():
    with pytest.raises(PipelineError, match="invalid run name"):
        check_run_name("../x")
