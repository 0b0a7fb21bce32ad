"""Progress of long stages (issue 18 item 6): a stage reports, the engine draws, only on a terminal outside CI."""

from __future__ import annotations

import io
import threading

from pipeline.progress import TerminalBars, wanted
from stages.common.progress import reporting, tracked


class _Recorder:
    """A reporter that keeps every bar's label, total, unit and updates."""

    def __init__(self):
        self.bars: list[dict] = []

    def __call__(self, label, total, unit):
        bar = {"label": label, "total": total, "unit": unit, "updates": [], "closed": False}
        self.bars.append(bar)

        class _Bar:
            def update(self, n=1):
                bar["updates"].append(n)

            def close(self):
                bar["closed"] = True

        return _Bar()


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_without_a_reporter_reporting_does_nothing():
    with tracked("frames") as report:
        report(3, 10)  # nobody listens: no error, no output


def test_a_reporter_gets_the_increments_of_cumulative_counts():
    rec = _Recorder()
    with reporting(rec), tracked("frames", unit="frame") as report:
        for done in (16, 32, 32, 40):  # a repeated count adds nothing
            report(done, 40)
    assert rec.bars == [{"label": "frames", "total": 40, "unit": "frame", "updates": [16, 16, 8], "closed": True}]
    with tracked("frames") as report:  # uninstalled when the block ends
        report(1, 1)
    assert len(rec.bars) == 1


def test_a_bar_opens_only_when_work_is_reported():
    rec = _Recorder()
    with reporting(rec), tracked("frames"):
        pass
    assert rec.bars == []


def test_partition_threads_see_the_installed_reporter():
    """The engine's local scheduler runs partitions in threads: the reporter is per process, not per thread."""
    rec = _Recorder()

    def work():
        with tracked("rows") as report:
            report(5, 5)

    with reporting(rec):
        t = threading.Thread(target=work)
        t.start()
        t.join()
    assert [b["updates"] for b in rec.bars] == [[5]]


def test_bars_only_on_a_terminal_outside_ci():
    assert wanted(False, _Tty(), {})
    assert wanted(False, _Tty(), {"CI": "false"})
    assert not wanted(True, _Tty(), {})  # --no-progress
    assert not wanted(False, io.StringIO(), {})  # a pipe or a log file
    for ci in ("true", "1", "yes"):
        assert not wanted(False, _Tty(), {"CI": ci})


def test_terminal_bars_show_done_total_rate_and_eta_labelled_by_stage():
    out = _Tty()
    bars = TerminalBars(out)
    bars.stage = "simulate"
    bar = bars("frames", 40, "frame")
    bar.update(10)
    bar.refresh()
    bar.close()
    text = out.getvalue()
    assert "simulate frames" in text and "10/40" in text and "frame/s" in text and "<" in text  # elapsed<ETA


def test_ingest_reports_every_message_of_a_real_bag(husky_bag):
    """A field bag's ingest shows messages read out of the bag index's count (the Husky bag: its fixes,
    odometry and IMU messages as ../shared/data/README.md lists them)."""
    import yaml

    from stages.ingest import ingest
    from stages.ingest.config import IngestConfig
    from tests.conftest import HUSKY_RUN

    n_fix, n_odom, n_imu = 989, 3952, 11865
    config = IngestConfig.model_validate(yaml.safe_load(HUSKY_RUN.format(bag=husky_bag))["ingest"])
    rec = _Recorder()
    with reporting(rec):
        outputs = {name for name, _ in ingest([husky_bag], config=config)}
    assert "gnss" in outputs and "imu" in outputs
    [bar] = rec.bars
    assert bar["label"] == "messages" and bar["total"] == n_fix + n_odom + n_imu
    assert sum(bar["updates"]) == bar["total"] and bar["closed"]
