"""What a waiting study prints of its running runs (no LAMMPS, no processes)."""
import json
import time

from pycrush import study as study_mod


def test_a_waiting_study_shows_each_running_run_from_its_progress_json(tmp_path):
    """A paper-scale study runs for hours: besides the counts, a line per running run (from
    the progress.json its driver rewrites), never for a queued or finished one."""
    class Future:
        def __init__(self, polls):
            self.polls = polls

        def result(self):
            return 0

    class Executor:
        def state(self, f):
            f.polls -= 1
            return "running" if f.polls > 0 else "done"

    run = tmp_path / "run"
    run.mkdir()
    (run / "progress.json").write_text(json.dumps(dict(
        stage="compress", fraction=0.4, fields={"strain": "9.80%", "events": 30}, eta_s=600.0,
        elapsed_s=120.0, updated=time.time())))
    lines = []
    codes = study_mod._wait(Executor(), {"a/seed-1": Future(3), "b/seed-1": Future(3)}, lines.append,
                            "runs", quiet_every=0.0, folders={"a/seed-1": run, "b/seed-1": tmp_path / "none"},
                            detail_every=0.0)
    assert codes == {"a/seed-1": 0, "b/seed-1": 0}
    detail = [l for l in lines if "a/seed-1" in l]
    assert detail and detail[0] == ("study:   a/seed-1: compress 40.0 % (strain 9.80%, events 30), "
                                    "2.0 min in this stage, ETA 10 min at the recent rate")
    assert not any("b/seed-1" in l for l in lines)          # no progress.json yet: no line
    assert study_mod.run_progress(tmp_path / "none") == ""
