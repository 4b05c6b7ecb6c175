"""The recorder: every message under `asa/<site>/**` into MCAP files that open in Foxglove and replay.

Metadata records in each file: `asa.session` (site, participant, group, start, the hashes of the config files
beside the recorder, the default model); `asa.service:<name>` for each service seen running (host, pid, the
hash of its effective config, the model it serves), from its health reports; `asa.trial:<task>:<trial>` for
each trial started. A file opened by rotation carries the latest service records and the running trial's."""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import msgspec

from common import keys
from common.bus import Mode, RawMessage
from common.bus.keyexpr import intersects
from common.codec import DecodeError, decode_any
from common.config import ServiceConfig
from common.messages import Health, TaskEvent
from common.runtime import Service, ServiceContext
from services.recorder.writer import RecordingWriter

REPO_ROOT = Path(__file__).resolve().parents[2]


# The simulated devices' own links that the services turn into bus messages, recorded in that form only: the
# Polar BLE notifications and the radar's serial bytes (decoded under raw/), the arms' encoder and target frames
# (ArmState and JointCommand under arm/, at the same rates) and the face camera (raw/face). The overhead RGB-D
# link is kept: it is the only record of the frames perception localized in, and what it replays from.
SIM_LINKS = ("sim/ble/**", "sim/serial/**", "sim/arm/**", "sim/camera/face")
EXCLUDED_CACHE = 4096  # keys whose exclusion is remembered (the keys of a session are few; a flood resets it)


class RecorderConfig(ServiceConfig, frozen=True, kw_only=True, forbid_unknown_fields=True):
    directory: str = "runs/recordings"
    name: str = ""  # file prefix; empty = recording-<UTC timestamp>
    # relative to asa/<site>/: the simulator's device links whose content the services publish (see SIM_LINKS)
    exclude: list[str] = msgspec.field(default_factory=lambda: list(SIM_LINKS))
    flush_s: float = 0.5  # a kill -9 loses at most this much
    max_bytes: int = 2 << 30
    max_duration_s: float = 3600.0
    participant: str = ""
    group: str = ""
    config_files: list[str] = msgspec.field(default_factory=lambda: ["deploy/config/*.toml"])
    model_manifest: str = "models/estimator/fusion.json"
    capacity: int = 8192
    # arrivals are taken in batches at least this often, not one wake of the loop each (~0.1 ms of a core per
    # message at the sim profile's ~1 000 a second); capacity holds ~4 s of them
    batch_s: float = 0.02


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def session_metadata(cfg: RecorderConfig, site: str) -> dict[str, str]:
    meta = {
        "site": site,
        "participant": cfg.participant,
        "group": cfg.group,
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    for pattern in cfg.config_files:
        for path in sorted(REPO_ROOT.glob(pattern)):
            meta[f"config:{path.relative_to(REPO_ROOT)}"] = _sha256(path)
    manifest = REPO_ROOT / cfg.model_manifest
    if manifest.exists():
        info = json.loads(manifest.read_text())
        meta["model_id"] = str(info.get("model_id", ""))
        meta["model_manifest_sha256"] = _sha256(manifest)
    return meta


class Recorder(Service):
    """Subscribes to everything (raw, undecoded), decodes each payload once, writes JSON + schema to MCAP."""

    name = "recorder"
    Config = RecorderConfig

    def start(self, ctx: ServiceContext) -> None:
        cfg: RecorderConfig = self.config  # type: ignore[assignment]
        if cfg.flush_s <= 0 or cfg.flush_s > 1.0:
            raise ValueError(f"recorder.flush_s must be in (0, 1] s (a kill may lose that much), got {cfg.flush_s}")
        self.ctx = ctx
        directory = Path(cfg.directory)
        if not directory.is_absolute():
            directory = REPO_ROOT / directory
        name = cfg.name or time.strftime("recording-%Y%m%d-%H%M%S", time.gmtime())
        meta = session_metadata(cfg, ctx.site) | {"start_t_ns": str(ctx.now_ns())}  # event time the session began
        self.writer = RecordingWriter(directory, name, meta, cfg.max_bytes, cfg.max_duration_s)
        root = keys.root(ctx.site)
        self.exclude = [f"{root}/{e}" for e in cfg.exclude]
        self._is_excluded: dict[str, bool] = {}
        self.undecodable = 0
        self.excluded = 0
        self._services: dict[str, dict[str, str]] = {}
        ctx.subscribe(
            keys.everything(ctx.site), None, self.on_raw, mode=Mode.FIFO, capacity=cfg.capacity, max_delay_s=cfg.batch_s
        )
        ctx.every(cfg.flush_s, lambda _t: self.writer.flush())

    def on_raw(self, raw: RawMessage) -> None:
        excluded = self._is_excluded.get(raw.key)
        if excluded is None:
            if len(self._is_excluded) >= EXCLUDED_CACHE:
                self._is_excluded.clear()
            excluded = self._is_excluded[raw.key] = any(intersects(e, raw.key) for e in self.exclude)
        if excluded:
            self.excluded += 1
            return
        try:
            msg = decode_any(raw.payload, raw.encoding, raw.key)
        except DecodeError as exc:
            self.undecodable += 1
            if self.undecodable <= 5:
                self.ctx.log.warning("not recorded: %s", exc)
            return
        self.writer.write(raw.key, msg, raw.t_recv_ns)
        if isinstance(msg, TaskEvent) and msg.kind == "start":
            trial = {"participant": msg.participant, "group": msg.group, "task": str(msg.task), "trial": str(msg.trial)}
            # one record per trial (read_metadata keeps a name's last), and the running one in every rotated file
            self.writer.add_metadata(f"asa.trial:{msg.task}:{msg.trial}", {**trial, "t_ns": str(msg.t_ns)}, keep=True)
        elif isinstance(msg, Health):
            self._service_seen(msg)

    def _service_seen(self, h: Health) -> None:
        """A record of each service as it runs: its host, pid, effective config's hash and facts (the model)."""
        record = {"host": h.host, "pid": str(h.pid), "config_sha256": h.config_sha256, **h.info}
        if self._services.get(h.service) != record:
            self._services[h.service] = record
            self.writer.add_metadata(f"asa.service:{h.service}", record, keep=True)

    def stop(self) -> None:
        self.writer.close()

    def health_extra(self) -> dict[str, float]:
        return {
            "messages": float(self.writer.total_messages),
            "files": float(len(self.writer.paths)),
            "undecodable": float(self.undecodable),
            "excluded": float(self.excluded),
        }
