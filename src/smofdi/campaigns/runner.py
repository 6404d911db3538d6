"""Running a campaign: locally on threads (default) or on a ``dask.distributed`` cluster.

Each run is a pure function of the campaign file, its run number and the calibrated
threshold: its random draws come from ``numpy.random.default_rng([seed, run])``. Runs are
grouped in chunks; a finished chunk is written atomically to ``OUT/chunks/`` as Parquet, so a
campaign interrupted anywhere (Ctrl-C, a killed process, a lost worker) resumes with
``resume=True`` and ends with every run exactly once, whatever the number of workers.
"""

from __future__ import annotations

import functools
import json
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from ..detection.decision import Threshold
from ..errors import ConfigError
from ..faults import PLOE, Bias, Stuck
from ..models.hsv import HSVModel
from ..pipeline import closed_loop
from ..simulation import Scenario, Simulator, Uncertainty
from .config import CampaignConfig

__all__ = ["prepare", "draw_run", "execute_chunk", "run_campaign", "CampaignStore",
           "chunk_ids"]

_CONTEXTS: dict = {}
_THRESHOLDS: dict = {}


@functools.lru_cache(maxsize=64)
def _digest(config: CampaignConfig) -> str:
    return config.digest()


def _context(config: CampaignConfig, threshold: Threshold | None = None):
    """(closed loop, scheme, nominal simulator) for this process, built once per config."""
    key = (_digest(config), None if threshold is None else (threshold.level,
                                                             threshold.reference))
    if key not in _CONTEXTS:
        from ..detection.scheme import build_scheme

        model = HSVModel.build(config.vehicle, config.aero)
        loop = closed_loop(model)
        scheme = build_scheme(loop.linear, sigma=config.sigma)
        if threshold is not None:
            scheme = replace(scheme, threshold=threshold)
        _CONTEXTS[key] = (loop, scheme, loop.simulator(observers=scheme.observers()))
    return _CONTEXTS[key]


def prepare(config: CampaignConfig) -> Threshold:
    """Design the observers and calibrate the threshold on fault-free runs (their draws use
    ``default_rng([seed, 2**32])``, apart from every campaign run). Deterministic, so it is
    computed once per configuration and process."""
    key = _digest(config)
    if key not in _THRESHOLDS:
        _THRESHOLDS[key] = _calibrate(config)
    return _THRESHOLDS[key]


def _calibrate(config: CampaignConfig) -> Threshold:
    from ..study import calibrated_scheme

    loop, scheme, _ = _context(config)
    rng = np.random.default_rng([config.seed, 2**32])
    calibrated, _ = calibrated_scheme(
        loop, runs=config.calibration_runs, rng=rng, maneuver=config.maneuver,
        duration=config.duration, dt=config.dt, false_alarm_rate=config.false_alarm_rate,
        margin=config.margin, scheme=scheme,
        uncertainty=Uncertainty((float(np.mean(config.eta_amplitude)),), (1.0,), (0.0,)))
    return calibrated.threshold


def draw_run(config: CampaignConfig, run: int) -> dict:
    """The parameters of run ``run``: fault, onset, initial state, dispersions."""
    rng = np.random.default_rng([config.seed, run])
    spec: dict = {"run": run, "kind": "none", "actuator": 0, "size": np.nan, "onset": np.nan}
    if rng.random() >= config.fault_free_fraction:
        kind = config.kinds[rng.integers(len(config.kinds))]
        values = {"stuck": config.stuck_values, "ploe": config.ploe_effectiveness,
                  "bias": config.bias_values}[kind]
        onset = (rng.uniform(*config.onset[:2]) if config.onset_range
                 else config.onset[rng.integers(len(config.onset))])
        spec.update(kind=kind, actuator=int(config.actuators[rng.integers(len(config.actuators))]),
                    size=float(values[rng.integers(len(values))]), onset=float(onset))
    x0 = rng.normal(0.0, 1.0, 6) * np.array(config.initial_state_std)
    spec.update({f"x0_{j}": float(v) for j, v in enumerate(x0)})
    spec["eta_amplitude"] = float(rng.uniform(*config.eta_amplitude))
    spec["mass_scale"] = float(rng.uniform(*config.mass_scale))
    spec["noise_seed"] = int(rng.integers(2**31))
    return spec


def _scenario(config: CampaignConfig, spec: dict) -> Scenario:
    faults = ()
    if spec["kind"] != "none":
        start, end = spec["onset"], min(spec["onset"] + config.fault_duration, config.duration)
        make = {"stuck": lambda: Stuck(spec["actuator"], start, end, value=spec["size"]),
                "ploe": lambda: PLOE(spec["actuator"], start, end, effectiveness=spec["size"]),
                "bias": lambda: Bias(spec["actuator"], start, end, value=spec["size"])}
        faults = (make[spec["kind"]](),)
    return Scenario(duration=config.duration, dt=config.dt, faults=faults,
                    initial_state=tuple(spec[f"x0_{j}"] for j in range(6)),
                    uncertainty=Uncertainty((spec["eta_amplitude"],), (1.0,), (0.0,)),
                    noise_std=config.noise_std, seed=spec["noise_seed"],
                    maneuver=config.maneuver, record_every=1, label=f"run {spec['run']}")


def _simulator(config, spec, loop, nominal: Simulator) -> Simulator:
    if spec["mass_scale"] == 1.0:
        return nominal
    # model dispersion: the plant's mass differs; controller and observers stay nominal
    vehicle = replace(loop.model.vehicle, mass=loop.model.vehicle.mass * spec["mass_scale"])
    return nominal.with_model(loop.model.with_vehicle(vehicle))


def _one(config, threshold, spec) -> dict:
    loop, scheme, nominal = _context(config, threshold)
    row = dict(spec)
    try:
        scenario = _scenario(config, spec)
        result = _simulator(config, spec, loop, nominal).run(scenario)
        diagnosis = scheme.diagnose(result)
        metrics = diagnosis.metrics(scenario.faults)
        normalised = diagnosis.residual / diagnosis.threshold  # in units of the threshold
        armed = result.t >= scheme.settings.arming_time
        onset = spec["onset"] if spec["kind"] != "none" else np.inf
        before = armed & (result.t < onset)
        after = armed & (result.t >= onset) & (result.t <= onset + config.fault_duration)
        iso, est = diagnosis.isolation, diagnosis.estimate
        row.update(
            status=result.status.value, message=result.message, t_end=result.t_end,
            detected=diagnosis.detected, detection_time=diagnosis.detection_time,
            delay=metrics.delay, false_alarm=metrics.false_alarm, missed=metrics.missed,
            isolated_actuator=iso.actuator if iso else None,
            isolation_confidence=iso.confidence if iso else None,
            candidates=",".join(map(str, iso.candidates)) if iso else "",
            correct_isolation=metrics.correct_isolation,
            estimate_kind=est.kind if est else None, lambda_hat=est.lam if est else None,
            offset_hat=est.offset if est else None, estimate_error=metrics.estimate_error,
            peak_before=float(np.max(normalised[before])) if np.any(before) else 0.0,
            peak_after=float(np.max(normalised[after])) if np.any(after) else 0.0)
    except Exception as exc:  # a failing run is recorded, the campaign goes on
        row.update(status="failed", message=f"{type(exc).__name__}: {exc}")
    return row


def execute_chunk(config: CampaignConfig, threshold: Threshold, runs, workers: int = 1
                  ) -> list[dict]:
    """Rows of the given runs (one per run), on ``workers`` threads."""
    specs = [draw_run(config, int(r)) for r in runs]
    if workers <= 1:
        return [_one(config, threshold, s) for s in specs]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(lambda s: _one(config, threshold, s), specs))


def chunk_ids(config: CampaignConfig, runs: int) -> list[tuple[int, range]]:
    size = config.chunk_size
    return [(k, range(k * size, min((k + 1) * size, runs))) for k in range((runs + size - 1)
                                                                           // size)]


_FLOATS = ("size", "onset", "eta_amplitude", "mass_scale", "t_end", "detection_time", "delay",
           "isolation_confidence", "lambda_hat", "offset_hat", "estimate_error", "peak_before",
           "peak_after") + tuple(f"x0_{j}" for j in range(6))
_BOOLS = ("detected", "false_alarm", "missed", "correct_isolation")
_INTS = ("run", "actuator", "noise_seed", "isolated_actuator")
_STRINGS = ("kind", "status", "message", "candidates", "estimate_kind")


def _typed(frame: pd.DataFrame) -> pd.DataFrame:
    """One schema for every chunk (a failed run leaves most columns empty)."""
    frame = frame.reindex(columns=list(_INTS[:1]) + [c for c in frame.columns if c != "run"]
                          + [c for c in _FLOATS + _BOOLS + _INTS + _STRINGS
                             if c not in frame.columns])
    for column in _FLOATS:
        frame[column] = pd.to_numeric(frame[column], errors="coerce").astype("float64")
    for column in _BOOLS:
        frame[column] = frame[column].astype("boolean")
    for column in _INTS:
        frame[column] = pd.to_numeric(frame[column], errors="coerce").astype("Int64")
    for column in _STRINGS:
        frame[column] = frame[column].astype("string")
    return frame


class CampaignStore:
    """``OUT/campaign.json`` (config, digest, threshold) and ``OUT/chunks/chunk-NNNNN.parquet``."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.chunks = self.folder / "chunks"

    def manifest(self) -> dict | None:
        path = self.folder / "campaign.json"
        return json.loads(path.read_text()) if path.exists() else None

    def start(self, config: CampaignConfig, threshold: Threshold, runs: int, resume: bool
              ) -> Threshold:
        existing = self.manifest()
        if existing is not None:
            if not resume:
                raise ConfigError(f"{self.folder} already holds a campaign; pass --resume to "
                                  f"continue it or choose another --out")
            if existing["digest"] != config.digest():
                raise ConfigError(f"{self.folder} holds a different campaign (digest "
                                  f"{existing['digest']} != {config.digest()}); use another --out")
            return Threshold(**existing["threshold"])
        self.chunks.mkdir(parents=True, exist_ok=True)
        manifest = {"config": config.to_dict(), "digest": config.digest(), "runs": runs,
                    "threshold": {"level": threshold.level, "reference": threshold.reference}}
        self._atomic(self.folder / "campaign.json", json.dumps(manifest, indent=2).encode())
        return threshold

    def _atomic(self, path: Path, data: bytes) -> None:
        tmp = path.with_suffix(path.suffix + f".tmp{os.getpid()}")
        tmp.write_bytes(data)
        os.replace(tmp, path)

    def path(self, chunk: int) -> Path:
        return self.chunks / f"chunk-{chunk:05d}.parquet"

    def done(self) -> set[int]:
        if not self.chunks.exists():
            return set()
        return {int(p.stem.split("-")[1]) for p in self.chunks.glob("chunk-*.parquet")}

    def write(self, chunk: int, rows: list[dict]) -> None:
        frame = _typed(pd.DataFrame(rows))
        tmp = self.path(chunk).with_suffix(f".tmp{os.getpid()}")
        frame.to_parquet(tmp, index=False)
        os.replace(tmp, self.path(chunk))

    def read(self) -> pd.DataFrame:
        files = sorted(self.chunks.glob("chunk-*.parquet"))
        if not files:
            return pd.DataFrame()
        frame = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
        return frame.sort_values("run").reset_index(drop=True)


class _Progress:
    def __init__(self, total: int, done: int, enabled: bool):
        self.total, self.done, self.enabled = total, done, enabled
        self.start, self.first = time.perf_counter(), done

    def update(self, count: int) -> None:
        self.done += count
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        rate = (self.done - self.first) / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float("inf")
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        print(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} runs "
              f"{rate:.1f} runs/s, {left:.0f} s left", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled:
            print(file=sys.stderr)


def _remote_chunk(config_dict: dict, threshold: tuple[float, float], runs: list[int]):
    from .config import CampaignConfig

    config = CampaignConfig(**{k: tuple(v) if isinstance(v, list) else v
                               for k, v in config_dict.items()})
    return execute_chunk(config, Threshold(*threshold), runs, workers=1)


def run_campaign(config: CampaignConfig, out: str | Path, *, workers: int | None = None,
                 scheduler: str | None = None, resume: bool = False, runs: int | None = None,
                 progress: bool = True) -> pd.DataFrame:
    """Run (or resume) a campaign into ``out``; returns one row per run.

    ``workers`` threads locally (default all cores), or the ``dask.distributed`` cluster at
    ``scheduler``. ``runs`` caps the number of runs.
    """
    total = min(config.runs, runs) if runs else config.runs
    store = CampaignStore(out)
    store.folder.mkdir(parents=True, exist_ok=True)
    manifest = store.manifest()
    if manifest is not None and resume:
        threshold = Threshold(**manifest["threshold"])
        if manifest["digest"] != config.digest():
            raise ConfigError(f"{store.folder} holds a different campaign; use another --out")
    else:
        threshold = prepare(config)
    threshold = store.start(config, threshold, total, resume)
    chunks = chunk_ids(config, total)
    done = store.done()
    todo = [(k, r) for k, r in chunks if k not in done]
    bar = _Progress(total, sum(len(r) for k, r in chunks if k in done), progress)
    try:
        if scheduler:
            from distributed import Client, as_completed

            with Client(scheduler) as client:
                payload = config.to_dict()
                futures = {client.submit(_remote_chunk, payload,
                                         (threshold.level, threshold.reference), list(r),
                                         key=f"smofdi-{config.digest()}-{k}", retries=3): k
                           for k, r in todo}
                for future in as_completed(futures):
                    k = futures[future]
                    rows = future.result()
                    store.write(k, rows)
                    bar.update(len(rows))
        else:
            # one pool for the whole campaign: workers run ahead into the next chunks while a
            # finished chunk is written, so no thread idles at chunk boundaries
            threads = workers or os.cpu_count() or 1
            pool = ThreadPoolExecutor(max_workers=threads)
            try:
                pending = [(k, [pool.submit(_one, config, threshold, draw_run(config, run))
                                for run in r]) for k, r in todo]
                for k, futures in pending:
                    rows = [f.result() for f in futures]
                    store.write(k, rows)
                    bar.update(len(rows))
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
    finally:
        bar.close()
    return store.read()
