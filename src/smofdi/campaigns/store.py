"""The campaign store: ``OUT/campaign.json`` (configuration, digest, threshold) and one
Parquet file per finished chunk, ``OUT/chunks/chunk-NNNNN.parquet``, each written atomically
(a temporary file renamed into place), so an interrupted campaign resumes from its chunks."""

from __future__ import annotations

import functools
import json
import os
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from ..detection.decision import Threshold
from ..errors import ConfigError
from .config import CampaignConfig

__all__ = ["CampaignStore", "chunk_ids", "typed_rows"]

_FLOATS = ("size", "onset", "size2", "onset2", "eta_amplitude", "mass_scale", "mach_offset",
           "altitude_offset", "t_end",
           "detection_time", "delay",
           "isolation_confidence", "lambda_hat", "offset_hat", "estimate_error",
           "estimate_relative_error", "sliding_lost_fraction", "peak_before",
           "peak_after", "attitude_error_max", "ftc_engaged_at", "ftc_after_detection",
           "ftc_deficit", "t_end_ftc", "attitude_error_max_ftc") + tuple(f"x0_{j}"
                                                                       for j in range(6))
_BOOLS = ("detected", "false_alarm", "missed", "correct_isolation", "ambiguous_isolation",
          "kind_correct", "survived", "ftc_engaged", "ftc_feasible", "feasible_true",
          "survived_ftc")
_INTS = ("run", "actuator", "actuator2", "noise_seed", "isolated_actuator")
_STRINGS = ("kind", "kind2", "status", "message", "candidates", "estimate_kind",
            "isolated_actuators", "ftc_mode", "ftc_actuators", "ftc_reason", "status_ftc")


def chunk_ids(config: CampaignConfig, runs: int) -> list[tuple[int, range]]:
    """``(chunk number, run ids)`` of the first ``runs`` runs."""
    size = config.chunk_size
    return [(k, range(k * size, min((k + 1) * size, runs)))
            for k in range((runs + size - 1) // size)]


#: every column of a result row, in the stored order: the draws, then the outcome
COLUMNS = ("run", "kind", "actuator", "size", "onset", "kind2", "actuator2", "size2", "onset2",
           *(f"x0_{j}" for j in range(6)),
           "eta_amplitude", "mass_scale", "mach_offset", "altitude_offset", "noise_seed",
           "status", "message", "t_end",
           "detected", "detection_time", "delay", "false_alarm", "missed",
           "isolated_actuator", "isolation_confidence", "candidates", "isolated_actuators",
           "correct_isolation", "ambiguous_isolation", "estimate_kind", "kind_correct",
           "lambda_hat", "offset_hat", "estimate_error", "estimate_relative_error",
           "sliding_lost_fraction", "peak_before", "peak_after",
           # survival (smofdi.ftc.survived) and, with ftc = true, the run flown with FTC
           "survived", "attitude_error_max", "ftc_engaged", "ftc_engaged_at",
           "ftc_after_detection", "ftc_mode", "ftc_actuators", "ftc_feasible", "ftc_deficit",
           "ftc_reason", "feasible_true", "status_ftc", "t_end_ftc", "survived_ftc",
           "attitude_error_max_ftc")


@functools.lru_cache(maxsize=1)
def schema() -> pa.Schema:
    """The Parquet schema of a chunk, with the pandas metadata that restores the nullable
    dtypes (``Int64``, ``boolean``, ``string``) on reading."""
    return pa.Schema.from_pandas(typed_rows([{"run": 0}]).iloc[:0], preserve_index=False)


def _cell(value):
    if value is None or isinstance(value, (str, bool, int, float)):
        return value
    return value.item() if hasattr(value, "item") else value


def typed_rows(rows: list[dict]) -> pd.DataFrame:
    """One schema for every chunk (a failed run leaves most columns empty)."""
    frame = pd.DataFrame(rows).reindex(columns=list(COLUMNS))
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
    """``OUT/campaign.json`` and ``OUT/chunks/chunk-NNNNN.parquet``."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.chunks = self.folder / "chunks"

    def manifest(self) -> dict | None:
        path = self.folder / "campaign.json"
        return json.loads(path.read_text()) if path.exists() else None

    def start(self, config: CampaignConfig, threshold: Threshold, runs: int, resume: bool
              ) -> Threshold:
        """Write the manifest of a new campaign, or check the one being resumed; returns the
        threshold the runs use (the stored one when resuming)."""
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
                    "threshold": threshold.to_dict()}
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
        """One chunk's rows, written straight by pyarrow against :func:`schema` (a failed
        run leaves its outcome columns empty)."""
        columns = {name: [_cell(row.get(name)) for row in rows] for name in COLUMNS}
        for name in _FLOATS:  # a missing number is NaN, as pandas reads it
            columns[name] = [float("nan") if v is None else float(v) for v in columns[name]]
        table = pa.Table.from_pydict(columns, schema=schema())
        tmp = self.path(chunk).with_suffix(f".tmp{os.getpid()}")
        pq.write_table(table, tmp)
        os.replace(tmp, self.path(chunk))

    def read(self) -> pd.DataFrame:
        files = sorted(self.chunks.glob("chunk-*.parquet"))
        if not files:
            return pd.DataFrame()
        frame = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
        return frame.sort_values("run").reset_index(drop=True)
