"""The campaign store: ``OUT/campaign.json`` (configuration, digest, threshold) and one
Parquet file per finished chunk, ``OUT/chunks/chunk-NNNNN.parquet``, each written atomically
(a temporary file renamed into place), so an interrupted campaign resumes from its chunks."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pandas as pd

from ..detection.decision import Threshold
from ..errors import ConfigError
from .config import CampaignConfig

__all__ = ["CampaignStore", "chunk_ids", "typed_rows"]

_FLOATS = ("size", "onset", "eta_amplitude", "mass_scale", "t_end", "detection_time", "delay",
           "isolation_confidence", "lambda_hat", "offset_hat", "estimate_error", "peak_before",
           "peak_after") + tuple(f"x0_{j}" for j in range(6))
_BOOLS = ("detected", "false_alarm", "missed", "correct_isolation")
_INTS = ("run", "actuator", "noise_seed", "isolated_actuator")
_STRINGS = ("kind", "status", "message", "candidates", "estimate_kind")


def chunk_ids(config: CampaignConfig, runs: int) -> list[tuple[int, range]]:
    """``(chunk number, run ids)`` of the first ``runs`` runs."""
    size = config.chunk_size
    return [(k, range(k * size, min((k + 1) * size, runs)))
            for k in range((runs + size - 1) // size)]


def typed_rows(rows: list[dict]) -> pd.DataFrame:
    """One schema for every chunk (a failed run leaves most columns empty)."""
    frame = pd.DataFrame(rows)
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
        frame = typed_rows(rows)
        tmp = self.path(chunk).with_suffix(f".tmp{os.getpid()}")
        frame.to_parquet(tmp, index=False)
        os.replace(tmp, self.path(chunk))

    def read(self) -> pd.DataFrame:
        files = sorted(self.chunks.glob("chunk-*.parquet"))
        if not files:
            return pd.DataFrame()
        frame = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
        return frame.sort_values("run").reset_index(drop=True)
