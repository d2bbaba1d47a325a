"""The deployed system against exact truth: rendered flights run through detect + track + range with a given model.

Two flights (dsops/synth): an axial approach (one drone along the optical axis, ``axial_m`` = from, to) and a
crossing pass (two drones of one class on one image row, at ``crossing_m`` = near, far metres; mid-way the near one
hides part of the far one), flown once per seed of ``seeds``: a seed draws the background, the drone's build, its
elevation and lighting, and one pair of flights is one draw of those, so the scores pool over several seeds (one
measured quickstart model's range error spans 2.7-11.7 % across seeds 0-5; no results file keeps that run). Each
goes through ``detect_stream`` (dsops/deploy/detect.py, its default reporting: tracks measured in the frame, and
tracks hidden behind another's measured box) and is scored per frame against the rendered truth:

  detection rate   true drones matched by a reported object (IoU >= ``iou_match``, one to one) / true drones
  extra per true   reported objects matched to no true drone / true drones
  id switches      CLEAR-MOT IDSW of the track ids matched to each true drone (dsops/deploy/metrics.py: a drone
                   keeps its track while that track's box overlaps it by ``iou_match``)
  range error      |D - D_true| / D_true of the matched objects with a distance: mean and P95 per distance band
                   (``bands_m`` edges, by the true distance) and over all
  FPS              1000 / mean per-frame latency (detect + track + range; rendering excluded)

``GOALS`` are issue 14's targets for the quickstart's INT8 model; the report says which are met.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np

from dsops.core.errors import UsageError
from dsops.deploy.detect import DetectConfig, Frame, detect_stream
from dsops.deploy.metrics import TrackMatch, range_error_stats
from dsops.deploy.refine import RefineKeys
from dsops.inference import Backend
from dsops.deploy.tracker import TrackerConfig
from dsops.optics.camera import get_camera
from dsops.synth.dataset import SequenceConfig, SynthConfig, render_clip, render_crossing

REPORT_KIND = "dsops.deploy-eval"
# 2: flights of several seeds (``seeds``), ``pooled`` per flight kind; 3: CLEAR-MOT's carried-over matches (an
# ID switch is no longer counted where two overlapping boxes were paired crosswise for a frame)
REPORT_SCHEMA_VERSION = 3
FLIGHTS = ("axial", "crossing")
# (metric, flight or "all", comparison, target)
GOALS = (("detection_rate", "all", ">=", 0.95), ("extra_per_true", "all", "<=", 0.05),
         ("id_switches", "crossing", "<=", 0), ("range_mean_rel_error", "all", "<=", 0.05))


@dataclass(frozen=True)
class FlightsConfig(RefineKeys):
    """deploy_eval's params; with ``refine``, ``refine_fill`` and ``refine_max_zoom`` of RefineKeys."""
    camera: str = "synth-vga"              # camera profile name or YAML (the flights' and the ranging's)
    cls: str = "drone1"                    # the drones' class (a class the model knows)
    fps: float = 30.0
    axial_m: tuple[float, float] = (3.0, 30.0)      # approach from, to (metres)
    axial_frames: int = 60
    crossing_m: tuple[float, float] = (8.0, 11.0)   # near, far (metres)
    crossing_frames: int = 90
    bands_m: tuple[float, ...] = (0.0, 5.0, 10.0, 20.0, 50.0)  # distance band edges for the range error
    iou_match: float = 0.3
    conf: float = 0.25                     # detector confidence threshold
    imgsz: int | None = None               # network input size (None: the model's)
    size_velocity: bool = False            # EKF extension (constant-velocity box size)
    seeds: tuple[int, ...] = (0, 1, 2)     # renders' seeds: both flights once per seed, scores pooled

    def __post_init__(self):
        if not 0 < self.crossing_m[0] < self.crossing_m[1]:
            raise UsageError(f"crossing_m must be near < far, got {list(self.crossing_m)}")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise UsageError(f"seeds must be one or more distinct seeds, got {list(self.seeds)}")
        if list(self.bands_m) != sorted(self.bands_m) or len(self.bands_m) < 2:
            raise UsageError(f"bands_m must be at least two increasing edges, got {list(self.bands_m)}")
        super().__post_init__()

    @classmethod
    def from_dict(cls, d: dict) -> "FlightsConfig":
        tuples = {k: tuple(v) for k, v in d.items() if k in ("axial_m", "crossing_m", "bands_m", "seeds")}
        return cls(**{**d, **tuples})

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


@dataclass
class _Score:
    """Per-frame tallies of one flight."""
    drones: int
    true: int = 0
    found: int = 0
    reported: int = 0
    coasting: int = 0
    hidden: int = 0
    latency_ms: list = field(default_factory=list)
    match: TrackMatch = field(default_factory=TrackMatch)   # drones to tracks per frame (CLEAR-MOT)
    errors: list = field(default_factory=list)          # (true distance, relative error)
    series: list = field(default_factory=list)          # per drone {"true_m", "measured_m", "track_id"}


def flight_frames(cfg: FlightsConfig, name: str, seed: int, *, draw: bool = True):
    """(Frame, true objects) per frame of flight ``name`` ("axial" or "crossing") rendered with ``seed``; objects
    in drone order. ``draw=False``: the same truth, no pixels (Frame.rgb None)."""
    cam = get_camera(cfg.camera)
    if name == "axial":
        seq = SequenceConfig(clips=1, frames=cfg.axial_frames, fps=cfg.fps, trajectory="axial", d0=cfg.axial_m[0],
                             d1=cfg.axial_m[1], cls=cfg.cls)
        scfg = SynthConfig(camera=cam, pose="fixed", sequence=seq, seed=seed)
        clip = render_clip(scfg, 0, draw=draw)
    else:
        seq = SequenceConfig(clips=1, frames=cfg.crossing_frames, fps=cfg.fps, trajectory="lateral", cls=cfg.cls)
        scfg = SynthConfig(camera=cam, pose="fixed", sequence=seq, seed=seed)
        clip = render_crossing(scfg, 0, *cfg.crossing_m, draw=draw)
    for f, t, rgb, objs, _ in clip:
        yield Frame(f, t, f"{name}#{f}", rgb), objs


def run_flight(backend: Backend, cfg: FlightsConfig, name: str, seed: int) -> dict:
    """One flight ("axial" or "crossing") of ``seed`` through detect + track + range (a new tracker); its scores and
    per-frame series."""
    cam = get_camera(cfg.camera)
    drones = 1 if name == "axial" else 2
    truth: list = []

    def frames():
        for fr, objs in flight_frames(cfg, name, seed):
            truth.append(objs)
            yield fr

    dcfg = DetectConfig(conf=cfg.conf, camera=cam, refine=cfg.refine_config(),
                        tracker=replace(TrackerConfig(), ekf=replace(TrackerConfig().ekf,
                                                                      size_velocity=cfg.size_velocity)))
    s = _Score(drones, match=TrackMatch(cfg.iou_match),
               series=[{"true_m": [], "measured_m": [], "track_id": []} for _ in range(drones)])
    for rec in detect_stream(frames(), backend, dcfg):
        objs = truth[rec.frame]
        tb = np.array([o.box.xyxy for o in objs]).reshape(-1, 4)
        shown = list(rec.objects)
        pairs = dict(s.match.update(tb, [o.xyxy for o in shown], [o.track_id for o in shown]))
        s.true += len(objs)
        s.found += len(pairs)
        s.reported += len(shown)
        s.coasting += rec.coasting
        s.hidden += sum(o.hidden_by is not None for o in shown)
        s.latency_ms.append(rec.latency_ms)
        for g, o in enumerate(objs):
            e = pairs.get(g)
            d = shown[e].distance_m if e is not None else None
            if d is not None:
                s.errors.append((o.distance_m, abs(d - o.distance_m) / o.distance_m))
            ser = s.series[g]
            ser["true_m"].append(round(o.distance_m, 4))
            ser["measured_m"].append(None if d is None else round(d, 4))
            ser["track_id"].append(None if e is None else shown[e].track_id)
    return _summary(cfg, name, seed, s, truth)


def _summary(cfg: FlightsConfig, name: str, seed: int, s: _Score, truth: list) -> dict:
    dist = [o.distance_m for objs in truth for o in objs]
    width = [o.box.xyxy[2] - o.box.xyxy[0] for objs in truth for o in objs]
    lat = float(np.mean(s.latency_ms)) if s.latency_ms else None
    return {"name": name, "seed": seed, "frames": len(truth), "drones": s.drones,
            "distance_m": [round(min(dist), 3), round(max(dist), 3)],
            "width_px": [round(min(width), 1), round(max(width), 1)],
            "true_objects": s.true, "found": s.found, "detection_rate": s.found / max(s.true, 1),
            "reported": s.reported, "extra_objects": s.reported - s.found,
            "extra_per_true": (s.reported - s.found) / max(s.true, 1), "coasting": s.coasting, "hidden": s.hidden,
            "tracks": s.match.tracks, "id_switches": s.match.id_switches,
            "range": range_error_stats(s.errors, cfg.bands_m), "latency_ms_mean": lat,
            "fps": 1000.0 / lat if lat else None, "series": s.series}


def evaluate_flights(backend: Backend, cfg: FlightsConfig = FlightsConfig(), *, model: str = "") -> dict:
    """The report (schemas/deploy-eval.schema.json): both flights of every seed, their scores pooled over all
    flights (``overall``) and per flight kind (``pooled``), and the goals."""
    from dsops import __version__

    flights = [run_flight(backend, cfg, name, seed) for seed in cfg.seeds for name in FLIGHTS]
    overall = _pool(flights, cfg.bands_m)
    pooled = {name: _pool([f for f in flights if f["name"] == name], cfg.bands_m) for name in FLIGHTS}
    by = {"all": overall, **pooled}
    goals = []
    for metric, where, op, target in GOALS:
        v = by[where]["range"]["mean_rel_error"] if metric == "range_mean_rel_error" else by[where][metric]
        met = v is not None and (v >= target if op == ">=" else v <= target)
        if metric == "id_switches":   # no switch is no merit where the drones were not tracked
            met = met and all(f["tracks"] >= f["drones"] for f in flights if where in ("all", f["name"]))
        goals.append({"metric": metric, "flight": where, "target": f"{op} {target}", "value": v, "met": met})
    return {"kind": REPORT_KIND, "schema_version": REPORT_SCHEMA_VERSION, "dsops_version": __version__,
            "model": model, "backend": backend.kind, "config": cfg.to_dict(), "overall": overall, "pooled": pooled,
            "flights": flights, "goals": goals}


def _pool(flights: list[dict], bands_m) -> dict:
    """The scores of several flights as one: counts summed, range errors and latencies pooled per frame."""
    true = sum(f["true_objects"] for f in flights)
    errors = [(t, abs(m - t) / t) for f in flights for ser in f["series"]
              for t, m in zip(ser["true_m"], ser["measured_m"]) if m is not None]
    lat = sum(f["latency_ms_mean"] * f["frames"] for f in flights) / sum(f["frames"] for f in flights)
    return {"flights": len(flights), "true_objects": true,
            "detection_rate": sum(f["found"] for f in flights) / max(true, 1),
            "extra_per_true": sum(f["extra_objects"] for f in flights) / max(true, 1),
            "id_switches": sum(f["id_switches"] for f in flights),
            "range": range_error_stats(errors, bands_m), "fps": 1000.0 / lat}


def plot_flights(report: dict, path) -> None:
    """One PNG: measured vs true distance per frame, relative range error per band, matched track ids per drone."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    for f in report["flights"]:
        for g, ser in enumerate(f["series"]):
            x = np.arange(len(ser["true_m"]))
            lbl = f"{f['name']} seed {f['seed']}" + (f" drone {g}" if f["drones"] > 1 else "")
            line, = ax[0].plot(x, ser["true_m"], lw=1, label=f"{lbl}: true")
            m = np.array([np.nan if v is None else v for v in ser["measured_m"]])
            ax[0].plot(x, m, ".", ms=4, color=line.get_color(), label=f"{lbl}: measured")
    ax[0].set(xlabel="frame", ylabel="distance (m)", title="distance: true (line), measured (dots)")
    ax[0].legend(fontsize=6, ncol=2 if len(report["flights"]) > 2 else 1)
    bands = report["overall"]["range"]["bands"]
    xs = np.arange(len(bands))
    ax[1].bar(xs - 0.2, [100 * b["mean_rel_error"] for b in bands], 0.4, label="mean")
    ax[1].bar(xs + 0.2, [100 * b["p95_rel_error"] for b in bands], 0.4, label="P95")
    ax[1].set_xticks(xs, [f"{b['from_m']:g}-{b['to_m']:g} m\n(n={b['n']})" for b in bands])
    ax[1].axhline(5, color="k", lw=0.8, ls="--")
    ax[1].set(ylabel="relative range error (%)", title="range error per distance band (goal: mean <= 5 %)")
    ax[1].legend(fontsize=8)
    crossings = [f for f in report["flights"] if f["name"] == "crossing"]
    for k, c in enumerate(crossings):   # each flight's ids start at 1: stack the seeds' rows apart
        for g, ser in enumerate(c["series"]):
            ids = np.array([np.nan if v is None else v for v in ser["track_id"]], float)
            ax[2].plot(np.arange(len(ids)), ids + 0.08 * g + 3 * k, "o", ms=3, label=f"seed {c['seed']} drone {g}")
    ax[2].set(xlabel="frame", ylabel="track id matched (seeds 3 apart)",
              title=f"crossing: {report['pooled']['crossing']['id_switches']} ID switches, "
              f"{sum(c['tracks'] for c in crossings)} tracks, {len(crossings)} flights")
    ax[2].legend(fontsize=8)
    o = report["overall"]
    fig.suptitle(f"{report['model']} [{report['backend']}]: found {100 * o['detection_rate']:.1f} %, "
                 f"{o['extra_per_true']:.3f} extra per true, {o['fps']:.1f} FPS", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
