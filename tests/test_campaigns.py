"""Campaigns: validation before any run, resumable store, local = Dask, lost workers."""

import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from smofdi.campaigns import draw_run, load_campaign, run_campaign, summarise_campaign
from smofdi.errors import ConfigError

SMALL = """
[campaign]
name = "small"
seed = 11
runs = {runs}
duration = 8.0
dt = 0.01
chunk_size = 2

[detector]
calibration_runs = 4

[faults]
kinds = ["stuck", "ploe"]
actuators = [1, 2, 3, 4]
stuck_values = [0.006]
ploe_effectiveness = [0.2]
onset = [4.0]
fault_duration = 3.0
fault_free_fraction = 0.25

[dispersion]
eta_amplitude = [0.005, 0.015]
mass_scale = [0.99, 1.01]
"""


@pytest.fixture
def campaign_file(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SMALL.format(runs=12))
    return path


def cli(*args, **kwargs):
    return subprocess.Popen([sys.executable, "-m", "smofdi.cli", "campaign", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def same_rows(a: pd.DataFrame, b: pd.DataFrame) -> None:
    assert list(a.run) == list(b.run)
    pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True))


@pytest.mark.parametrize("mutate, key", [
    (lambda t: t.replace('kinds = ["stuck", "ploe"]', 'kinds = ["stuck", "jam"]'), "kinds"),
    (lambda t: t.replace("chunk_size = 2", "chunk_sise = 2"), "chunk_sise"),
    (lambda t: t.replace("ploe_effectiveness = [0.2]", "ploe_effectiveness = [1.2]"),
     "ploe_effectiveness"),
    (lambda t: t.replace("onset = [4.0]", "onset = [9.0]"), "onset"),
    (lambda t: t.replace("runs = 12", "runs = 0"), "runs"),
    (lambda t: t + "\n[sensors]\nframe_rate = 5.0\n", "frame_rate"),
    (lambda t: t + "\n[sensors]\nnoise_std = [1e-4, 1e-4]\n", "noise_std"),
    (lambda t: t + "\n[sensors]\ndelay = 900\n", "delay"),
    (lambda t: t.replace("[dispersion]", "[dispersion]\nnoise_std = [1e-4, 1e-4, 1e-4, 1e-4]"),
     "noise_std"),
    (lambda t: t.replace("fault_duration = 3.0", "fault_duration = 1e-300"), "fault_duration"),
    (lambda t: "trajectory = 3.0\n" + t, "trajectory"),
    (lambda t: t.replace("duration = 8.0", "duration = 1e9"), "duration / dt"),
    (lambda t: t.replace("calibration_runs = 4", "calibration_runs = 4\nlayer_gain = -200"),
     "layer_gain"),
    (lambda t: t.replace("calibration_runs = 4",
                         "calibration_runs = 4\nlayer_gain = 200\nsigma = 0.01"),
     "both sigma and layer_gain"),
])
def test_malformed_campaign_is_rejected_before_any_run(tmp_path, campaign_file, mutate, key):
    campaign_file.write_text(mutate(campaign_file.read_text()))
    with pytest.raises(ConfigError, match=key):
        load_campaign(campaign_file)
    out = tmp_path / "out"
    done = cli(str(campaign_file), "--out", str(out), "--quiet")
    _, stderr = done.communicate(timeout=120)
    assert done.returncode == 2 and key in stderr
    assert not (out / "chunks").exists()


def test_the_layer_gain_sets_each_observers_boundary_layer_and_step(campaign_file):
    """``[detector] layer_gain``: every SMO of the campaign's scheme gets ``sigma = rho /
    layer_gain``, and its RK4 step (set by the layer's mode) grows as the gain falls."""
    from smofdi.campaigns.context import context
    from smofdi.campaigns.summary import conditions
    from smofdi.detection.scheme import LAYER_GAIN, build_scheme

    default = load_campaign(campaign_file)
    campaign_file.write_text(campaign_file.read_text().replace(
        "calibration_runs = 4", "calibration_runs = 4\nlayer_gain = 200.0"))
    wide = load_campaign(campaign_file)
    assert wide.layer_gain == 200.0 and default.layer_gain is None
    assert wide.digest() != default.digest()
    assert "rho / 200 1/s" in conditions(wide)["boundary_layer"]
    assert f"rho / {LAYER_GAIN:g} 1/s" in conditions(default)["boundary_layer"]
    narrow_scheme = context(default).scheme
    scheme = context(wide).scheme
    for narrow, design in zip(narrow_scheme.observers(), scheme.observers(), strict=True):
        assert design.sigma == pytest.approx(design.rho / 200.0, rel=1e-12)
        assert narrow.sigma == pytest.approx(narrow.rho / LAYER_GAIN, rel=1e-12)
        # the layer's mode -rho / sigma (times P2's scale) sets the step: 2.5x the gain,
        # a little less than 2.5x the step (the sliding error's own l_v adds to the mode)
        assert 2.3 < design.max_step() / narrow.max_step() <= 2.5 + 1e-12
    with pytest.raises(ValueError, match="not both"):
        build_scheme(context(default).loop.linear, sigma=0.01, layer_gain=200.0)


def test_draws_depend_only_on_seed_and_run(campaign_file):
    config = load_campaign(campaign_file)
    assert draw_run(config, 5) == draw_run(config, 5)
    assert draw_run(config, 5) != draw_run(config, 6)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted local campaign."""
    folder = tmp_path_factory.mktemp("campaign")
    path = folder / "small.toml"
    path.write_text(SMALL.format(runs=12))
    frame = run_campaign(load_campaign(path), folder / "reference", workers=2, progress=False)
    return path, frame


def test_forked_workers_give_the_rows_of_one_worker(tmp_path, reference, monkeypatch):
    """Two workers fork (smofdi.processes) and fly the chunks in their own processes; the
    rows are those of the campaign flown in turn in this process."""
    import os

    from smofdi.campaigns import runner
    from smofdi.processes import can_fork

    path, expected = reference
    pid = os.getpid()
    original = runner.run_one
    log = tmp_path / "pids"

    def logged(config, threshold, spec):
        with open(log, "a") as handle:  # one short append per run, from any process
            handle.write(f"{os.getpid()}\n")
        return original(config, threshold, spec)

    monkeypatch.setattr(runner, "run_one", logged)
    forked = run_campaign(load_campaign(path), tmp_path / "forked", workers=2, progress=False)
    where = set(map(int, log.read_text().split()))
    # in the two children (one may, on a loaded machine, take every chunk), never here
    assert (pid not in where and 1 <= len(where) <= 2) if can_fork() else where == {pid}
    monkeypatch.undo()
    single = run_campaign(load_campaign(path), tmp_path / "single", workers=1, progress=False)
    same_rows(forked, expected)
    same_rows(single, expected)


def test_the_rows_a_campaign_returns_are_those_its_chunk_files_hold(tmp_path, reference):
    """run_campaign returns the rows from the tables it wrote, not from reading the chunk
    files back: the same values and dtypes as a fresh store reading every file, also when
    some chunks come from the files and some from memory (a resumed campaign)."""
    import json

    import pyarrow.parquet as pq

    from smofdi.campaigns import CampaignStore, chunk_ids
    from smofdi.campaigns.store import IDENTITY_KEY

    path, frame = reference
    config = load_campaign(path)
    chunks = chunk_ids(config, config.runs)
    files = CampaignStore(expected_folder(path)).read(chunks)
    assert len(files) == config.runs and list(frame.dtypes) == list(files.dtypes)
    pd.testing.assert_frame_equal(frame, files, check_exact=True)
    folder = tmp_path / "copy"
    shutil.copytree(expected_folder(path), folder)
    mixed = CampaignStore(folder)
    for k, runs in chunks[::2]:  # half the chunks written again by this store, held
        identity = json.loads(pq.read_schema(mixed.path(k)).metadata[IDENTITY_KEY])
        mixed.write(k, files[files.run.isin(runs)].to_dict("records"), identity)
    assert sorted(mixed._written) == [k for k, _ in chunks[::2]]
    pd.testing.assert_frame_equal(mixed.read(chunks), files, check_exact=True)
    pd.testing.assert_frame_equal(CampaignStore(folder).read(chunks), files, check_exact=True)


@pytest.mark.parametrize("dies_on", [0, 5, 11])
def test_a_worker_that_dies_leaves_its_chunks_to_threads(tmp_path, reference, monkeypatch,
                                                         dies_on):
    """A forked worker killed mid-campaign (here: it exits on one run) breaks the pool, found
    at a result or at the next submission; the chunks not written yet are flown on threads,
    every run once, the rows unchanged."""
    import os

    from smofdi.campaigns import runner
    from smofdi.processes import can_fork

    if not can_fork():
        pytest.skip("no forked workers here")
    path, expected = reference
    pid = os.getpid()
    original = runner.run_one

    def dies(config, threshold, spec):
        if spec["run"] == dies_on and os.getpid() != pid:
            os._exit(1)
        return original(config, threshold, spec)

    monkeypatch.setattr(runner, "run_one", dies)
    threads, in_threads = [], runner._run_threads
    monkeypatch.setattr(runner, "_run_threads",
                        lambda *a: threads.append(a[2]) or in_threads(*a))
    frame = run_campaign(load_campaign(path), tmp_path / "broken", workers=2, progress=False)
    assert threads and any(dies_on in r for k, r in threads[0])
    assert list(frame.run) == list(range(12))
    same_rows(frame, expected)


def test_campaign_rows_and_summary(reference):
    _, frame = reference
    assert len(frame) == 12 and sorted(frame.run) == list(range(12))
    assert set(frame.status) <= {"completed", "diverged"}
    summary = summarise_campaign(frame)
    assert summary["runs"] == 12 and summary["failed"] == 0
    stuck = frame[frame.kind == "stuck"]
    assert len(stuck) >= 2  # the draws of this seed hold stuck faults: the checks below bite
    assert stuck.detected.all() and not stuck.false_alarm.any()
    assert ((stuck.delay >= 0) & (stuck.delay < 0.1)).all()
    for _, row in stuck.iterrows():  # isolated to the faulty surface (3 and 4 as a pair)
        assert str(row.actuator) in row.candidates.split(","), (row.actuator, row.candidates)
    clean = frame[frame.kind == "none"]
    assert len(clean) >= 1 and not clean.detected.any()
    # the summary's figures are the rows' own
    ok = frame[frame.status == "completed"]
    faulty = ok[ok.kind != "none"]
    assert summary["detection_probability"] == pytest.approx(
        float((faulty.detected & ~faulty.false_alarm).mean()))
    assert summary["false_alarm_rate"] == pytest.approx(float(ok.false_alarm.mean()))
    assert summary["delay"]["median"] == pytest.approx(float(faulty.delay.dropna().median()))


def test_sigkilled_campaign_resumes_to_the_same_rows(tmp_path, reference):
    path, expected = reference
    out = tmp_path / "killed"
    process = cli(str(path), "--out", str(out), "--workers", "1", "--quiet")
    deadline = time.time() + 240
    while time.time() < deadline:
        if len(list((out / "chunks").glob("chunk-*.parquet"))) >= 2 if (out / "chunks").exists() \
                else False:
            break
        time.sleep(0.005)  # a chunk of two 8 s runs takes ~30 ms: poll well inside it
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=30)
    stored = len(list((out / "chunks").glob("chunk-*.parquet")))
    assert 2 <= stored < 6, "the runner should have been killed part-way"
    again = cli(str(path), "--out", str(out), "--quiet")
    _, err = again.communicate(timeout=120)
    assert again.returncode == 2 and "--resume" in err  # refuses to overwrite
    resumed = cli(str(path), "--out", str(out), "--resume", "--quiet")
    _, err = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, err
    frame = pd.read_parquet(out / "chunks").sort_values("run").reset_index(drop=True)
    assert list(frame.run) == list(range(12))  # every run exactly once
    same_rows(frame, expected)


@pytest.fixture
def dask_cluster(tmp_path):
    pytest.importorskip("distributed")
    scheduler_file = tmp_path / "scheduler.json"
    dask = shutil.which("dask", path=os.path.dirname(sys.executable)) or shutil.which("dask")
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    scheduler = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
                                  "--no-dashboard", "--scheduler-file", str(scheduler_file)],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    workers = []
    try:
        deadline = time.time() + 60
        while not scheduler_file.exists() and time.time() < deadline:
            time.sleep(0.1)
        for _ in range(2):
            workers.append(subprocess.Popen(
                [dask, "worker", "--scheduler-file", str(scheduler_file), "--nthreads", "1",
                 "--nworkers", "1", "--no-dashboard", "--no-nanny"],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env))
        from distributed import Client

        with Client(scheduler_file=str(scheduler_file), timeout=60) as client:
            client.wait_for_workers(2, timeout=60)
            address = client.scheduler.address
        yield address, workers
    finally:
        for p in workers + [scheduler]:
            if p.poll() is None:
                p.kill()
                p.wait(timeout=30)


def test_dask_campaign_equals_the_local_one_and_survives_a_lost_worker(tmp_path, reference,
                                                                        dask_cluster):
    path, expected = reference
    address, workers = dask_cluster
    config = load_campaign(path)
    # the threshold of the local campaign is reused through its manifest: same results
    out = tmp_path / "dask"
    shutil.copytree(expected_folder(path), out)
    shutil.rmtree(out / "chunks")
    (out / "chunks").mkdir()

    import threading

    def kill_one_worker():
        while len(list((out / "chunks").glob("chunk-*.parquet"))) < 1:
            time.sleep(0.005)
        workers[0].send_signal(signal.SIGKILL)

    killer = threading.Thread(target=kill_one_worker, daemon=True)
    killer.start()
    frame = run_campaign(config, out, scheduler=address, resume=True, progress=False)
    killer.join(timeout=5)
    assert workers[0].poll() is not None  # the worker really died mid-campaign
    assert list(frame.run) == list(range(12))
    same_rows(frame, expected)


def expected_folder(path):
    return path.parent / "reference"


def test_failed_runs_are_recorded_not_fatal(reference):
    from smofdi.campaigns.execution import run_one

    path, _ = reference
    config = load_campaign(path)
    from smofdi.detection.decision import Threshold

    spec = draw_run(config, 0)
    spec["x0_0"] = float("nan")  # an invalid initial state: the run fails, the row stays
    row = run_one(config, Threshold(1.0, 0.01), spec)
    assert row["status"] == "failed" and "initial_state" in row["message"]
    assert np.isnan(row["x0_0"])


def test_sensor_campaign_calibrates_on_its_own_noise_and_reports_it(tmp_path, campaign_file):
    """A [sensors] table: the runs are sampled-data runs with noise, the threshold is
    calibrated on the campaign's own noisy fault-free draws (whitened, with channel scales),
    and the summary states the sensors it ran with."""
    from smofdi.campaigns import write_summary
    from smofdi.campaigns.context import prepare

    campaign_file.write_text(campaign_file.read_text() + """
[sensors]
noise_std = [2e-4, 2e-4, 2e-4, 1e-3]
frame_rate = 100.0
""")
    config = load_campaign(campaign_file)
    assert config.sensors.frame_rate == 100.0 and config.sensors.discrete
    threshold = prepare(config)
    assert threshold.scale is not None and len(threshold.scale) == 4
    frame = run_campaign(config, tmp_path / "out", progress=False)
    assert (frame.status == "completed").all() and not frame.false_alarm.any()
    stuck = frame[frame.kind == "stuck"]
    assert stuck.detected.all() and (stuck.delay <= 0.5).all()
    summary = write_summary(frame, tmp_path / "out", config)
    assert summary["conditions"]["sensors"]["noise_std"] == (2e-4, 2e-4, 2e-4, 1e-3)
    assert ("sensors sampled at 100 Hz, white noise of std (0.0002, 0.0002, 0.0002, 0.001) "
            "per sample") in (tmp_path / "out" / "report.html").read_text()


def test_report_re_flies_its_runs_from_the_store_and_compares_two_campaigns(reference,
                                                                           tmp_path):
    """The report of a real campaign: clean HTML, the drill-down runs re-flown from their
    draws give the stored alarms; ``smofdi report`` writes it again from the folder alone,
    and sets two campaigns side by side."""
    from smofdi.cli import main
    from smofdi.reporting import check_html

    path, frame = reference
    folder = expected_folder(path)
    done = main(["report", str(folder), "--out", str(tmp_path / "again")])
    assert done == 0
    text = (tmp_path / "again" / "report.html").read_text()
    assert check_html(text, tmp_path / "again") == []
    assert "latest detection" in text and "with the same alarm as stored" in text
    assert "the stored alarm was" not in text
    assert main(["report", str(folder), str(folder), "--label", "a", "b",
                 "--out", str(tmp_path / "both")]) == 0
    both = (tmp_path / "both" / "report.html").read_text()
    assert check_html(both, tmp_path / "both") == []
    assert "b − a" in both and "0 points" in both  # the same runs: no difference



def test_report_runs_drawn_on_forked_processes_are_those_drawn_in_turn(tmp_path, reference,
                                                                      monkeypatch):
    """The report's re-flown runs are flown and drawn on forked processes of their own
    while the campaign is summarised (never in this process), and give the same figures,
    byte for byte, and captions as when drawn here in turn."""
    from smofdi import processes
    from smofdi.campaigns import report

    path, frame = reference
    config = load_campaign(path)
    threshold = report.report_threshold(expected_folder(path), config)
    assert threshold is not None
    pid, log = os.getpid(), tmp_path / "pids"
    original = report._flown

    def logged(*args):
        with open(log, "a") as handle:
            handle.write(f"{os.getpid()}\n")
        return original(*args)

    monkeypatch.setattr(report, "_flown", logged)
    with report.drilled_down(frame, config, threshold) as flown:
        forked = flown()
    where = set(map(int, log.read_text().split()))
    picked = report._pick(frame)  # each on a child of its own
    assert len(forked) == len(picked) >= 1
    assert (pid not in where and len(where) == len(picked)) if processes.can_fork() \
        else where == {pid}
    monkeypatch.setattr(processes, "can_fork", lambda: False)
    with report.drilled_down(frame, config, threshold) as flown:
        in_turn = flown()
    assert pid in set(map(int, log.read_text().split()))
    assert [name for name, _, _ in forked] == [name for name, _, _ in in_turn]
    assert [png for _, png, _ in forked] == [png for _, png, _ in in_turn]
    assert [caption for _, _, caption in forked] == [c for _, _, c in in_turn]
    assert all("with the same alarm as stored" in caption for _, _, caption in forked)
    with report.drilled_down(frame, config, None) as flown:  # no threshold: no runs
        assert flown() == []

def _resumed(tmp_path, reference, damage, runs=None):
    """The reference campaign's folder, damaged, then resumed."""
    path, _ = reference
    out = tmp_path / "damaged"
    shutil.copytree(expected_folder(path), out)
    damage(out)
    return run_campaign(load_campaign(path), out, workers=2, resume=True, runs=runs,
                        progress=False)


def _foreign(out):
    """Chunks of another campaign (another seed) over this one's, its manifest lost."""
    other = out.parent / "other.toml"
    other.write_text(SMALL.format(runs=12).replace("seed = 11", "seed = 12"))
    run_campaign(load_campaign(other), out.parent / "other", workers=2, progress=False)
    shutil.rmtree(out / "chunks")
    shutil.copytree(out.parent / "other" / "chunks", out / "chunks")
    shutil.rmtree(out / "checksums")
    shutil.copytree(out.parent / "other" / "checksums", out / "checksums")
    (out / "campaign.json").unlink()


@pytest.mark.parametrize("name, damage, recomputed", [
    ("manifest missing", lambda out: (out / "campaign.json").unlink(), set()),
    ("manifest truncated", lambda out: (out / "campaign.json").write_text(
        (out / "campaign.json").read_text()[:40]), set()),
    ("chunk truncated", lambda out: (out / "chunks" / "chunk-00002.parquet").write_bytes(
        (out / "chunks" / "chunk-00002.parquet").read_bytes()[:300]), {2}),
    ("chunk empty", lambda out: (out / "chunks" / "chunk-00004.parquet").write_bytes(b""), {4}),
    ("chunk corrupted", lambda out: (out / "chunks" / "chunk-00001.parquet").write_bytes(
        bytes(b ^ 0x55 if i == 200 else b for i, b in enumerate(
            (out / "chunks" / "chunk-00001.parquet").read_bytes()))), {1}),
    ("chunk copied over another", lambda out: [
        shutil.copy(out / d / f"chunk-00000.{e}", out / d / f"chunk-00003.{e}")
        for d, e in (("chunks", "parquet"), ("checksums", "sha256"))], {3}),
    ("checksum missing", lambda out: (out / "checksums" / "chunk-00005.sha256").unlink(), {5}),
    ("another campaign's chunks", _foreign, {0, 1, 2, 3, 4, 5}),
])
def test_resume_verifies_every_chunk(tmp_path, reference, name, damage, recomputed):
    """Whatever happened to the store, a resume ends with each run exactly once and the rows
    of an uninterrupted campaign, and says which chunks it recomputed."""
    _, expected = reference
    frame = _resumed(tmp_path, reference, damage)
    assert list(frame.run) == list(range(12)), name
    same_rows(frame, expected)
    assert set(frame.attrs["recomputed"]) == recomputed, (name, frame.attrs["recomputed"])


def test_resume_with_another_number_of_runs(tmp_path, reference):
    path, expected = reference
    config = load_campaign(path)
    out = tmp_path / "grow"
    # 7 runs leave chunk 3 with run 6 alone; 12 on resume must not count it as done
    first = run_campaign(config, out, workers=2, runs=7, progress=False)
    assert list(first.run) == list(range(7))
    grown = run_campaign(config, out, workers=2, runs=12, resume=True, progress=False)
    assert list(grown.run) == list(range(12))
    same_rows(grown, expected)
    assert set(grown.attrs["recomputed"]) == {3}
    shrunk = run_campaign(config, out, workers=2, runs=5, resume=True, progress=False)
    assert list(shrunk.run) == list(range(5))
    same_rows(shrunk, expected.iloc[:5])


def test_a_damaged_manifest_without_resume_is_named(tmp_path, reference):
    path, _ = reference
    out = tmp_path / "bad"
    shutil.copytree(expected_folder(path), out)
    (out / "campaign.json").write_text("{")
    with pytest.raises(ConfigError, match="already holds a campaign"):
        run_campaign(load_campaign(path), out, progress=False)
    from smofdi.campaigns import CampaignStore

    with pytest.raises(ConfigError, match="campaign.json is damaged"):
        CampaignStore(out).manifest()


def test_an_unreachable_scheduler_fails_fast_and_blocks_nothing(tmp_path, campaign_file):
    out = tmp_path / "nowhere"
    started = time.time()
    with pytest.raises(ConfigError, match="127.0.0.1:9"):
        run_campaign(load_campaign(campaign_file), out, scheduler="tcp://127.0.0.1:9",
                     progress=False)
    assert time.time() - started < 30
    assert not (out / "campaign.json").exists()
    frame = run_campaign(load_campaign(campaign_file), out, workers=2, runs=4, progress=False)
    assert list(frame.run) == list(range(4))


def test_runs_are_drawn_chunk_by_chunk_a_bounded_number_ahead(tmp_path, campaign_file,
                                                              monkeypatch):
    """A campaign of a million runs draws and submits only the chunks in flight: stopped
    after its first chunk it has drawn a few chunks' runs, not the campaign's."""
    from smofdi.campaigns import runner, store

    config = load_campaign(campaign_file)
    drawn = []
    original = runner.draw_run
    monkeypatch.setattr(runner, "draw_run", lambda c, run: drawn.append(run) or original(c, run))

    def stop_after_first(self, chunk, rows, identity):
        raise KeyboardInterrupt

    monkeypatch.setattr(store.CampaignStore, "write", stop_after_first)
    with pytest.raises(KeyboardInterrupt):
        run_campaign(config, tmp_path / "huge", workers=2, runs=1_000_000, progress=False)
    in_flight = runner.IN_FLIGHT_PER_WORKER * 2 * config.chunk_size
    assert 0 < len(drawn) <= in_flight


def test_summary_json_is_standard_json_without_faulty_runs(tmp_path, reference):
    import json

    from smofdi.campaigns import write_summary

    _, frame = reference
    clean = frame[frame.kind == "none"]
    write_summary(clean, tmp_path)

    def refuse(name):
        raise ValueError(f"{name} is not JSON")

    summary = json.loads((tmp_path / "summary.json").read_text(), parse_constant=refuse)
    assert summary["detection_probability"] is None and summary["fault_free_runs"] == len(clean)
