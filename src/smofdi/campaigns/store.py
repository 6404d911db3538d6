"""The campaign store: ``OUT/campaign.json`` (configuration, digest, threshold) and one
Parquet file per finished chunk, ``OUT/chunks/chunk-NNNNN.parquet``, each written atomically
(a temporary file renamed into place), so an interrupted campaign resumes from its chunks.

The store knows what it holds. Every chunk carries its identity in its Parquet metadata
(the campaign's digest, the threshold's, the chunk number and its run-id range) and has a
SHA-256 checksum of its file, ``OUT/checksums/chunk-NNNNN.sha256``, written after the chunk
(``chunks/`` holds only Parquet files, so it reads as one dataset).
:meth:`CampaignStore.verify` counts a chunk as done only when the file reads, its checksum
matches, its identity is this campaign's and this chunk's, and it holds exactly the run ids
of its range; any other chunk is recomputed, and the reason is reported. So a resume with
another ``--runs``, a chunk copied from another campaign or over another chunk, a truncated,
empty or corrupted chunk, or a missing or damaged ``campaign.json`` ends with every run id
exactly once, equal to an uninterrupted campaign of that size.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from ..detection.decision import Threshold
from ..errors import ConfigError
from .config import CampaignConfig

__all__ = ["CampaignStore", "chunk_ids", "chunk_identity", "threshold_digest", "typed_rows",
           "flag"]


def flag(series) -> pd.Series:
    """A stored true/false column as a mask: missing values (runs that never got that far)
    count as false."""
    return series.fillna(False).astype(bool)


_FLOATS = ("size", "onset", "size2", "onset2", "eta_amplitude", "mass_scale", "mach_offset",
           "altitude_offset", "t_end",
           "detection_time", "delay",
           "isolation_confidence", "lambda_hat", "offset_hat", "estimate_error",
           "estimate_relative_error", "sliding_lost_fraction", "peak_before",
           "peak_after", "fault_signal_peak", "command_excursion", "attitude_error_max",
           "ftc_engaged_at", "ftc_after_detection",
           "ftc_deficit", "t_end_ftc", "attitude_error_max_ftc", "estimate_relative_error2",
           "estimate_relative_error2_ftc") + tuple(f"x0_{j}"
                                                                       for j in range(6))
_BOOLS = ("detected", "false_alarm", "missed", "correct_isolation", "ambiguous_isolation",
          "kind_correct", "survived", "ftc_engaged", "ftc_feasible", "feasible_true",
          "survived_ftc", "correct_isolation_ftc", "kind_correct2", "kind_correct2_ftc")
_INTS = ("run", "actuator", "actuator2", "noise_seed", "isolated_actuator")
_STRINGS = ("kind", "kind2", "status", "message", "candidates", "estimate_kind",
            "isolated_actuators", "ftc_mode", "ftc_actuators", "ftc_reason", "status_ftc",
            "isolated_actuators_ftc")


def chunk_ids(config: CampaignConfig, runs: int) -> list[tuple[int, range]]:
    """``(chunk number, run ids)`` of the first ``runs`` runs."""
    size = config.chunk_size
    return [(k, range(k * size, min((k + 1) * size, runs)))
            for k in range((runs + size - 1) // size)]


#: the Parquet metadata key of a chunk's identity
IDENTITY_KEY = b"smofdi.chunk"


def threshold_digest(threshold: Threshold) -> str:
    """A short hash of the threshold the runs are decided with."""
    text = json.dumps(threshold.to_dict(), sort_keys=True, default=float)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def chunk_identity(config: CampaignConfig, threshold: Threshold, chunk: int, runs: range
                   ) -> dict:
    """What a chunk of this campaign must say about itself."""
    return {"campaign": config.digest(), "threshold": threshold_digest(threshold),
            "chunk": int(chunk), "runs": [int(runs.start), int(runs.stop)]}


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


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
           # the second fault's estimate, when both are isolated
           "kind_correct2", "estimate_relative_error2",
           # what the first fault did to its surface (smofdi.campaigns.execution.fault_signals)
           "fault_signal_peak", "command_excursion",
           # survival (smofdi.ftc.survived) and, with ftc = true, the run flown with FTC
           "survived", "attitude_error_max", "ftc_engaged", "ftc_engaged_at",
           "ftc_after_detection", "ftc_mode", "ftc_actuators", "ftc_feasible", "ftc_deficit",
           "ftc_reason", "feasible_true", "status_ftc", "t_end_ftc", "survived_ftc",
           "attitude_error_max_ftc",
           # the reconfigured run's diagnosis (a second fault looked for there)
           "isolated_actuators_ftc", "correct_isolation_ftc", "kind_correct2_ftc",
           "estimate_relative_error2_ftc")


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
    """``OUT/campaign.json``, ``OUT/chunks/chunk-NNNNN.parquet`` and
    ``OUT/checksums/chunk-NNNNN.sha256``."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.chunks = self.folder / "chunks"
        # each chunk this store wrote, as the table it wrote: read() takes it from here
        self._written: dict[int, pa.Table] = {}

    @property
    def manifest_path(self) -> Path:
        return self.folder / "campaign.json"

    def manifest(self) -> dict | None:
        """The stored manifest, ``None`` when there is none; :class:`ConfigError` naming the
        file when it is damaged (not JSON, or without the digest and a valid threshold)."""
        path = self.manifest_path
        if not path.exists():
            return None
        try:
            manifest = json.loads(path.read_text())
            if not isinstance(manifest, dict) or not isinstance(manifest.get("digest"), str):
                raise ValueError("no campaign digest")
            Threshold(**manifest["threshold"])
        except (ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{path} is damaged ({type(exc).__name__}: {exc}); pass "
                              f"--resume to rebuild it from the campaign file (every chunk "
                              f"is verified) or choose another --out") from None
        return manifest

    def load(self) -> tuple[CampaignConfig, Threshold, pd.DataFrame]:
        """``(config, threshold, rows)`` of a finished or interrupted campaign folder (the
        rows of every chunk that verifies), for reports made after the run."""
        manifest = self.manifest()
        if manifest is None or "config" not in manifest:
            raise ConfigError(f"{self.folder} holds no campaign (no campaign.json): give the "
                              f"--out folder of a smofdi campaign")
        config = CampaignConfig.from_dict(manifest["config"])
        threshold = Threshold(**manifest["threshold"])
        chunks = chunk_ids(config, int(manifest.get("runs", config.runs)))
        done, _ = self.verify(chunks, lambda k, r: chunk_identity(config, threshold, k, r))
        if not done:
            raise ConfigError(f"{self.folder} holds no finished chunk: run smofdi campaign "
                              f"--resume --out {self.folder} first")
        return config, threshold, self.read([c for c in chunks if c[0] in done])

    def holds_chunks(self) -> bool:
        return self.chunks.exists() and any(self.chunks.glob("chunk-*.parquet"))

    def start(self, config: CampaignConfig, threshold: Threshold, runs: int, resume: bool
              ) -> Threshold:
        """Write the manifest of a new campaign, or check the one being resumed; returns the
        threshold the runs use (the stored one when resuming)."""
        try:
            existing = self.manifest()
        except ConfigError:
            if not resume:
                raise
            existing = None  # rebuilt below; the chunks are verified against it
        if existing is not None or self.holds_chunks():
            if not resume:
                raise ConfigError(f"{self.folder} already holds a campaign; pass --resume to "
                                  f"continue it or choose another --out")
            if existing is not None and existing["digest"] != config.digest():
                raise ConfigError(f"{self.folder} holds a different campaign (digest "
                                  f"{existing['digest']} != {config.digest()}); use another --out")
            if existing is not None:
                threshold = Threshold(**existing["threshold"])
        self.chunks.mkdir(parents=True, exist_ok=True)
        manifest = {"config": config.to_dict(), "digest": config.digest(), "runs": runs,
                    "threshold": threshold.to_dict()}
        self._atomic(self.manifest_path, json.dumps(manifest, indent=2).encode())
        return threshold

    def _atomic(self, path: Path, data: bytes) -> None:
        tmp = path.with_suffix(path.suffix + f".tmp{os.getpid()}")
        tmp.write_bytes(data)
        os.replace(tmp, path)

    def path(self, chunk: int) -> Path:
        return self.chunks / f"chunk-{chunk:05d}.parquet"

    def checksum_path(self, chunk: int) -> Path:
        return self.folder / "checksums" / f"chunk-{chunk:05d}.sha256"

    def write(self, chunk: int, rows: list[dict], identity: dict) -> None:
        """One chunk's rows, written straight by pyarrow against :func:`schema` (a failed
        run leaves its outcome columns empty), with its ``identity`` in the metadata, then
        its checksum; the rows' table (without the identity) is kept for :meth:`read`."""
        columns = {name: [_cell(row.get(name)) for row in rows] for name in COLUMNS}
        for name in _FLOATS:  # a missing number is NaN, as pandas reads it
            columns[name] = [float("nan") if v is None else float(v) for v in columns[name]]
        rows_table = pa.Table.from_pydict(columns, schema=schema())
        table = rows_table.replace_schema_metadata({**(rows_table.schema.metadata or {}),
                                                    IDENTITY_KEY: json.dumps(identity).encode()})
        path = self.path(chunk)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        pq.write_table(table, tmp)
        checksum = _sha256(tmp)
        os.replace(tmp, path)
        self.checksum_path(chunk).parent.mkdir(exist_ok=True)
        self._atomic(self.checksum_path(chunk), checksum.encode())
        self._written[chunk] = rows_table

    def check(self, chunk: int, identity: dict) -> str | None:
        """Why chunk ``chunk`` is not the finished chunk ``identity`` describes (``None``:
        it is)."""
        path, checksum = self.path(chunk), self.checksum_path(chunk)
        if not path.exists():
            return "missing"
        if not checksum.exists():
            return "no checksum (written while the campaign was stopped?)"
        if _sha256(path) != checksum.read_text().strip():
            return "checksum mismatch (truncated or corrupted)"
        try:
            stored = json.loads(pq.read_schema(path).metadata[IDENTITY_KEY])
            runs = pq.read_table(path, columns=["run"]).column("run").to_pylist()
        except Exception as exc:  # a file that is not a readable chunk of ours
            return f"unreadable ({type(exc).__name__}: {' '.join(str(exc).split())[:80]})"
        for key, what in (("campaign", "another campaign's"), ("threshold",
                          "decided with another threshold"), ("chunk", "another chunk's"),
                          ("runs", "another run range")):
            if stored.get(key) != identity[key]:
                return f"{what} ({key} {stored.get(key)} != {identity[key]})"
        if runs != list(range(*identity["runs"])):
            return "its run ids are not its range"
        return None

    def verify(self, chunks, identity_of) -> tuple[set[int], dict[int, str]]:
        """``(done, problems)``: the chunks that are finished and this campaign's, and, for
        the others present on disk, why they are recomputed. ``identity_of(k, runs)`` gives
        each chunk's expected identity."""
        done, problems = set(), {}
        for k, runs in chunks:
            if not self.path(k).exists():
                continue
            reason = self.check(k, identity_of(k, runs))
            if reason is None:
                done.add(k)
            else:
                problems[k] = reason
        return done, problems

    def read(self, chunks=None) -> pd.DataFrame:
        """The rows of ``chunks`` (``(k, runs)`` pairs; default every chunk file), sorted by
        run; with ``chunks``, every run id of theirs exactly once or a :class:`ConfigError`.
        A chunk this store wrote is taken as the table it wrote (the file holds the same);
        the others are read from their files."""
        if chunks is None:
            files, held = sorted(self.chunks.glob("chunk-*.parquet")), []
        else:
            files = [self.path(k) for k, _ in chunks if k not in self._written]
            held = [self._written[k] for k, _ in chunks if k in self._written]
        if not files and not held:
            return pd.DataFrame()
        # one pyarrow dataset over the files (read on threads) and one conversion: a
        # pandas frame per chunk cost 0.25 s per 1,000 runs, reading 10,000 runs' 400
        # chunk files back 0.7 s (the tables written, 0.07 s). The chunks share schema();
        # the conversion takes its pandas metadata, not the first chunk's identity.
        tables = held
        if files:
            table = ds.dataset([str(f) for f in files], format="parquet").to_table()
            tables = [table.replace_schema_metadata(
                {key: value for key, value in (table.schema.metadata or {}).items()
                 if key != IDENTITY_KEY})] + held
        frame = pa.concat_tables(tables).to_pandas()
        frame = frame.sort_values("run").reset_index(drop=True)
        if chunks is not None:
            expected = [r for _, runs in chunks for r in runs]
            if frame.run.tolist() != sorted(expected):
                raise ConfigError(f"{self.chunks} does not hold each run exactly once after "
                                  f"the campaign; rerun with --resume")
        return frame
