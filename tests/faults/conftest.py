"""What every fault case checks: one error line (no traceback) with a given exit status, and a project whose
husky run completed first, so a case can prove that the artifacts it had stay byte-identical."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from tests.conftest import HUSKY_RUN, Project


def one_line(rc: int, err: str, code: int = 1) -> str:
    """The single line the CLI printed on stderr for a refused input (log lines dropped), after checking the exit
    status ``code`` and that no traceback was printed."""
    assert rc == code, (rc, err)
    assert "Traceback" not in err, err
    lines = [ln for ln in err.strip().splitlines() if not ln[:2].isdigit()]  # drop log lines (HH:MM:SS ...)
    assert len(lines) == 1, err
    assert lines[0].startswith("orchard"), lines[0]
    return lines[0]


@dataclass
class Done:
    """A project whose run ``husky`` completed, with the snapshot of its artifacts then."""

    p: Project
    before: dict[str, bytes]

    def husky(self, old: str = "", new: str = "", extra: str = "", bag: str = "test1.bag") -> None:
        """Rewrite run husky's config: ``old`` replaced by ``new`` and ``extra`` appended."""
        self.p.write_run("husky", HUSKY_RUN.format(bag=bag).replace(old, new) + extra)

    def unchanged(self) -> bool:
        return self.p.snapshot("husky") == self.before and not self.leftovers()

    def leftovers(self) -> list[str]:
        """Staging folders and hidden temporary files a failed command left behind."""
        art, rep = self.p.root / "data" / "artifacts" / "husky", self.p.root / "reports" / "husky"
        staged = list((art / ".staging").iterdir()) if (art / ".staging").is_dir() else []
        temps = list(rep.glob(".*.tmp-*")) if rep.is_dir() else []
        return [str(x) for x in staged + temps]


@pytest.fixture
def done(husky_project: Project) -> Done:
    rc, _, err = husky_project.cli("run", "husky")
    assert rc == 0, err
    return Done(husky_project, husky_project.snapshot("husky"))
