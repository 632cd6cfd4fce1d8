"""What reaches the disk, and in which order, so that a power cut costs at most what the last
checkpoint had not saved: files synced before they replace the old ones, a CSV's rows synced before
a checkpoint that counts them; a CSV that lost rows is not resumed with a gap; a run whose disk is
full fails alone; a second signal still closes the environments."""

from lab import engine, envs
from lab.engine import sinks
from lab.files import record
from lab.files.writing import write_atomically, write_json

import gzip as gz
import json
import os
from pathlib import Path

import pytest
import torch
from helpers import folder_of, read_json, read_rows, run_in_process, without_wall_time

import a2c


class Disk:
    """Records, in order, each ``fsync`` (the file and its size then) and each ``os.replace`` (the
    size put in place, and the checkpoint's episodes and evaluations when it is a checkpoint)."""

    def __init__(self, monkeypatch) -> None:
        self.events: list[tuple] = []
        fsync, replace = os.fsync, os.replace

        def recorded_fsync(fd: int) -> None:
            fsync(fd)
            self.events.append(("fsync", Path(os.readlink(f"/proc/self/fd/{fd}")), os.fstat(fd).st_size))

        def recorded_replace(src, dst) -> None:
            replace(src, dst)
            counts = None
            if str(dst).endswith(".ckpt"):
                state = torch.load(dst)
                counts = (state["ledger"]["episode"], state["evaluation"]["evals_done"])
            self.events.append(("replace", Path(dst), Path(src), os.stat(dst).st_size, counts))

        monkeypatch.setattr(os, "fsync", recorded_fsync)
        monkeypatch.setattr(os, "replace", recorded_replace)

    def last_sync(self, path: Path, before: int) -> int:
        """The size of ``path`` when it was last synced before event ``before`` (-1: never)."""
        sizes = [e[2] for e in self.events[:before] if e[0] == "fsync" and e[1] == path]
        return sizes[-1] if sizes else -1


def head_bytes(path: Path, rows: int) -> int:
    """The bytes of the header and first ``rows`` rows of the CSV at ``path`` (none for none: a CSV
    gets its header with its first row)."""
    return sum(len(line) for line in path.read_bytes().splitlines(keepends=True)[: 1 + rows]) if rows else 0


def test_a_file_is_on_the_disk_before_it_replaces_the_old_one(tmp_path, monkeypatch):
    disk = Disk(monkeypatch)
    path, data = tmp_path / "seed_0.pt", b"x" * 1000
    path.write_bytes(b"old")
    write_atomically(path, data)
    assert disk.events == [("fsync", tmp_path / "seed_0.pt.tmp", 1000),  # the new file, whole
                           ("replace", path, tmp_path / "seed_0.pt.tmp", 1000, None),
                           ("fsync", tmp_path, tmp_path.stat().st_size)]  # the rename
    assert path.read_bytes() == data
    disk.events.clear()
    write_json(tmp_path / "seed_0.json", {"status": "completed"})
    assert [e[:2] for e in disk.events] == [("fsync", tmp_path / "seed_0.json.tmp"),
                                            ("replace", tmp_path / "seed_0.json"), ("fsync", tmp_path)]
    assert disk.events[0][2] == len(json.dumps({"status": "completed"}, indent=2)) + 1


@pytest.mark.parametrize("gzip", [False, True])
def test_no_checkpoint_or_status_counts_rows_that_are_not_on_the_disk(tmp_path, monkeypatch, gzip):
    """A batch of two runs checkpointed at nearly every update, evaluated every 300 steps: every file
    put in place was synced whole first and its folder after; every checkpoint found the rows and
    evaluations it counts synced; the JSON says completed only once all are on the disk."""
    disk = Disk(monkeypatch)
    flags = ["--total-steps", "1500", "--runs", "2", "--results-dir", str(tmp_path), "--quiet",
             "--checkpoint-every", "0.001", "--eval-every", "300", "--final-eval-episodes", "3",
             *(["--gzip"] if gzip else [])]
    parser = a2c.parser()
    jobs = parser.jobs(a2c.train, parser.parse_args(flags))
    assert engine.execute(jobs, lambda: False, lambda steps, returns: None) == [("completed", None)] * 2
    events = disk.events
    replaces = [i for i, e in enumerate(events) if e[0] == "replace"]
    for i in replaces:
        _, dst, src, size, _ = events[i]
        assert events[i - 1] == ("fsync", src, size) and events[i + 1][:2] == ("fsync", dst.parent)
    for job in jobs:
        files = job.files
        if gzip:  # the rows as they were before they were compressed
            for suffix in (".csv", ".eval.csv"):
                files.path(suffix).write_bytes(gz.decompress(files.path(suffix + ".gz").read_bytes()))
        checkpoints = [i for i in replaces if events[i][1] == files.checkpoint]
        assert len(checkpoints) > 10, len(checkpoints)
        for i in checkpoints:
            episodes, evaluations = events[i][4]
            assert disk.last_sync(files.csv, i) >= head_bytes(files.csv, episodes)
            assert disk.last_sync(files.eval_csv, i) >= head_bytes(files.eval_csv, evaluations)
        assert events[checkpoints[-1]][4][0] > 50 and events[checkpoints[-1]][4][1] >= 3  # rows to count
        completed = [i for i in replaces if events[i][1] == files.json][-1]
        assert read_json(files.json)["status"] == "completed"
        for csv in (files.csv, files.eval_csv):  # every row on the disk before the JSON says completed
            assert disk.last_sync(csv, completed) == head_bytes(csv, 10**9)
            if gzip:
                assert any(events[i][1] == csv.with_name(csv.name + ".gz") for i in replaces if i < completed)


def interrupted_batch(tmp_path: Path, updates: int) -> list:
    """A batch of two A2C runs stopped after about ``updates`` rounds, each with its checkpoint."""
    flags = ["--total-steps", "3000", "--runs", "2", "--results-dir", str(tmp_path), "--quiet"]
    parser = a2c.parser()
    jobs = parser.jobs(a2c.train, parser.parse_args(flags))
    asked = []

    def should_stop() -> bool:
        asked.append(True)
        return len(asked) > updates

    assert engine.execute(jobs, should_stop, lambda steps, returns: None) == [("interrupted", None)] * 2
    return jobs


@pytest.mark.parametrize("damage", ["cut", "torn", "edited"])
def test_a_csv_that_does_not_hold_its_checkpoint_rows_fails_its_resume_with_one_line(
        tmp_path, capfd, damage):
    """Seed 42's CSV lost rows its checkpoint counts (cut to 10 rows; its last row without its end)
    or its last row is not the checkpoint's episode (its env steps edited): resuming it would leave
    a gap or a broken row, so it fails, with one line naming the CSV and what is missing; seed 43
    resumes and completes."""
    jobs = interrupted_batch(tmp_path, 40)
    csv = jobs[0].files.csv
    info = read_json(jobs[0].files.json)
    episodes, env_steps = info["episodes"], info["env_steps"]
    assert len(read_rows(csv)) == episodes > 10
    lines = csv.read_text().splitlines(keepends=True)
    if damage == "cut":
        lines = lines[:11]
    elif damage == "torn":
        lines[-1] = lines[-1].rstrip("\n")
    else:
        lines[-1] = lines[-1].replace(f"{episodes},{env_steps},", f"{episodes},{env_steps - 1},", 1)
    csv.write_text("".join(lines))
    capfd.readouterr()
    status = run_in_process(a2c, "--total-steps", "3000", "--runs", "2", "--results-dir", str(tmp_path),
                            "--quiet")  # an exception that escaped would fail the test here
    stderr = capfd.readouterr().err  # a worker process's too
    failed = [line for line in stderr.splitlines() if "failed" in line]
    assert status == 1 and "Traceback" not in stderr, stderr
    missing = {"cut": f"{csv} has 10 whole rows, its run's checkpoint counts {episodes}",
               "torn": f"{csv} has {episodes - 1} whole rows, its run's checkpoint counts {episodes}",
               "edited": f"row {episodes} of {csv} is episode {episodes} at env step {env_steps - 1}, its "
                         f"run's checkpoint was saved after episode {episodes} at env step {env_steps}"}
    missing = missing[damage]
    label = csv.parent.name  # the folder its flags name: a2c-total_steps=3000
    assert len(failed) == 1, stderr
    assert f"{label} seed 42: failed: cannot resume: {missing}" in failed[0], stderr
    assert read_json(jobs[0].files.json)["status"] == "interrupted"  # to resume once the CSV is mended
    assert read_json(jobs[1].files.json)["status"] == "completed"


@pytest.mark.parametrize("flush_every", [0, 1e9])  # the rows reach the full disk at a flush, or a row
def test_a_full_disk_under_one_run_fails_it_alone_with_one_line(tmp_path, monkeypatch, capsys, flush_every):
    """Seed 42's CSV is on a full disk (``/dev/full``) from its first row; seed 43's is not: seed 42
    fails as soon as its rows cannot be written, naming its CSV; seed 43 goes on and completes."""
    opened = record.cut_and_open

    def full_for_seed_42(path: Path, lines: list[str]):
        handle = opened(path, lines)
        if path.name != "seed_42.csv":
            return handle
        handle.close()
        return open("/dev/full", "a")  # every write that reaches it: no space left on the device

    monkeypatch.setattr(record, "cut_and_open", full_for_seed_42)
    monkeypatch.setattr(sinks, "FLUSH_EVERY", flush_every)
    assert run_in_process(a2c, "--total-steps", "6000", "--runs", "2", "--workers", "1", "--results-dir",
                          str(tmp_path), "--quiet", "--checkpoint-every", "0") == 1
    lines = capsys.readouterr().err.strip().splitlines()
    folder = tmp_path / "CartPole-v1" / "a2c-total_steps=6000"
    assert len(lines) == 1 and lines[0].startswith(
        f"{folder.name} seed 42: failed: cannot write {folder / 'seed_42.csv'}: No space left on device"
    ), lines
    assert "Error" not in lines[0]  # no exception's class name
    failed, completed = read_json(folder / "seed_42.json"), read_json(folder / "seed_43.json")
    assert failed["status"] == "failed" and failed["env_steps"] < 6000  # it stopped when the disk was full
    assert completed["status"] == "completed" and completed["env_steps"] >= 6000
    assert len(read_rows(folder / "seed_43.csv")) == completed["episodes"]


class SecondSignal:
    """A stop flag whose second signal comes after ``steps`` checks of it, mid-episode."""

    def __init__(self, steps: int) -> None:
        self.steps = steps

    def __call__(self) -> bool:
        return self.steps <= 0

    @property
    def now(self) -> bool:
        self.steps -= 1
        return self.steps <= 0


def test_a_second_signal_still_closes_the_environments_and_the_evaluations(tmp_path, monkeypatch):
    closed = []
    monkeypatch.setattr(envs.EnvPool, "close", lambda pool: closed.append(pool))
    flags = ["--total-steps", "100000", "--runs", "2", "--results-dir", str(tmp_path), "--quiet",
             "--eval-every", "500", "--eval-episodes", "2"]
    parser = a2c.parser()
    jobs = parser.jobs(a2c.train, parser.parse_args(flags))
    runs = []
    made = engine.Runs

    def kept(*args, **kwargs):
        runs.append(made(*args, **kwargs))
        return runs[-1]

    monkeypatch.setattr(engine.runs, "Runs", kept)
    assert engine.execute(jobs, SecondSignal(300), lambda steps, returns: None) == [("interrupted", None)] * 2
    evaluator = runs[0].lifecycle.evaluations._evaluator
    assert evaluator is not None  # the runs had been evaluated
    assert closed == [runs[0].envs, evaluator.pool]


def left_beyond_its_checkpoint(tmp_path: Path) -> list:
    """A batch of two A2C runs whose checkpoint was saved after about 40 updates, and whose CSVs go on
    past it (a second signal ended them mid-episode, as a kill would): a resume cuts those rows."""
    jobs = interrupted_batch(tmp_path, 40)
    assert engine.execute(jobs, SecondSignal(300), lambda steps, returns: None) == [("interrupted", None)] * 2
    counted = torch.load(jobs[0].files.checkpoint)["ledger"]["episode"]
    assert len(read_rows(jobs[0].files.csv)) > counted > 10
    return jobs


def unfit(checkpoint: Path) -> None:
    state = torch.load(checkpoint)
    state["learned"].pop("value")
    torch.save(state, checkpoint)


RESUME_FAULTS = {  # what keeps seed 42 from resuming: (the damage, what its line says)
    "rows": (lambda files: files.csv.write_text("".join(files.csv.read_text().splitlines(True)[:11])),
             "has 10 whole rows, its run's checkpoint counts"),
    "damaged": (lambda files: files.checkpoint.write_bytes(b"not a checkpoint"),
                "it is damaged or not a checkpoint"),
    "unfit": (lambda files: unfit(files.checkpoint),
              "its piece 'learned' does not fit this run (no 'value')"),
}


@pytest.mark.parametrize("fault", RESUME_FAULTS)
def test_a_failed_resume_keeps_the_checkpoint_and_every_row_and_resumes_once_mended(tmp_path, capsys, fault):
    """Seed 42 cannot be resumed (its CSV lost rows, its checkpoint is damaged, or it does not fit
    the script's networks, which is found only once the CSVs would have been cut back): it fails with
    one line, which says how to resume it, and its checkpoint, CSVs and JSON's history stay as they
    were; seed 43 completes. Mended, the same command resumes seed 42 to the rows of a run never
    interrupted."""
    jobs = left_beyond_its_checkpoint(tmp_path / "runs")
    files = jobs[0].files
    whole = {suffix: files.path(suffix).read_bytes() for suffix in (".csv", ".eval.csv", ".ckpt")}
    damage, reason = RESUME_FAULTS[fault]
    damage(files)
    left = {suffix: files.path(suffix).read_bytes() for suffix in whole}
    history = read_json(files.json)
    flags = ["--total-steps", "3000", "--runs", "2", "--workers", "1", "--results-dir",
             str(tmp_path / "runs"), "--quiet"]
    assert run_in_process(a2c, *flags) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    failed = [line for line in lines if ": failed: " in line]
    label = files.csv.parent.name  # the folder its flags name: a2c-total_steps=3000
    assert len(failed) == 1 and failed[0].startswith(f"{label} seed 42: failed: cannot resume"), lines
    line = failed[0]
    assert reason in line and line.endswith(
        "; its checkpoint and rows are kept, and the same command resumes it once that is mended "
        f"(details in {files.json})"), line
    assert {suffix: files.path(suffix).read_bytes() for suffix in whole} == left  # nothing cut nor deleted
    info = read_json(files.json)
    assert info["status"] == "interrupted" and reason in info["error"]
    assert {k: v for k, v in info.items() if k not in ("status", "error")} == {
        k: v for k, v in history.items() if k not in ("status", "error")}
    assert read_json(jobs[1].files.json)["status"] == "completed"
    for suffix, data in whole.items():  # mended
        files.path(suffix).write_bytes(data)
    assert run_in_process(a2c, *flags) == 0
    assert f"{label} seed 42: resuming the run interrupted" in capsys.readouterr().err
    assert read_json(files.json)["status"] == "completed"
    assert run_in_process(a2c, *flags[:-2], str(tmp_path / "alone"), "--quiet") == 0
    alone = folder_of(a2c, tmp_path / "alone", *flags)
    for suffix in (".csv", ".eval.csv"):
        assert without_wall_time(read_rows(files.path(suffix))) == without_wall_time(
            read_rows(alone / f"seed_42{suffix}"))


def test_a_resumed_run_says_how_far_its_checkpoint_came_while_it_runs(tmp_path):
    """While a resumed run trains, its JSON counts its checkpoint's episodes, env steps and wall
    time, not those of a new run."""
    jobs = interrupted_batch(tmp_path, 40)
    counted = [torch.load(job.files.checkpoint)["ledger"] for job in jobs]
    seen = []

    def should_stop() -> bool:  # asked first once the runs have started
        seen.append([read_json(job.files.json) for job in jobs])
        return True

    assert engine.execute(jobs, should_stop, lambda steps, returns: None) == [("interrupted", None)] * 2
    for running, ledger in zip(seen[0], counted, strict=True):
        assert running["status"] == "running" and running["resumed_at_episode"] == [ledger["episode"]]
        assert (running["episodes"], running["env_steps"]) == (ledger["episode"], ledger["env_steps"])
        assert ledger["episode"] > 0
        assert running["wall_seconds"] >= ledger["wall_seconds"] > 0
