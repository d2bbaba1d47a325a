"""Main-process side of the RKNN conversion: write a job file, run the worker in the isolated environment with a
time limit, read back a validated result, and turn every failure into a DataError carrying the toolkit's log tail.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dsops.core.errors import DataError
from dsops.core.io import atomic_write_json
from dsops.core.schema import validate
from dsops.export.config import RknnConfig

WORKER = Path(__file__).resolve().with_name("rknn_worker.py")
LOG_TAIL = 40
# The NPU normalises the uint8 camera frame itself: (x - 0) / 255, the training input's [0, 1] scaling
MEAN_VALUES = [[0, 0, 0]]
STD_VALUES = [[255, 255, 255]]


@dataclass
class RknnResult:
    rknn: Path
    outputs: list[Path]          # raw simulator outputs, one .npz per simulated input
    toolkit_version: str
    timings_s: dict
    log: Path
    analysis_dir: Path | None
    settings: dict               # what went into RKNN.config()/build(), for the export manifest

    def load_outputs(self, i: int) -> list[np.ndarray]:
        with np.load(self.outputs[i]) as z:
            return [z[f"arr_{k}"] for k in range(len(z.files))]


def make_job(cfg: RknnConfig, onnx: Path, rknn: Path, dataset: Path, work: Path, simulate: list[Path],
             analysis_inputs: list[Path], float_ranges=()) -> dict:
    """The worker's job file. Every path is made absolute: the worker runs with ``work`` as its folder."""
    onnx, rknn, dataset, work = (Path(p).resolve() for p in (onnx, rknn, dataset, work))
    simulate, analysis_inputs = [Path(p).resolve() for p in simulate], [Path(p).resolve() for p in analysis_inputs]
    job = {
        "kind": "dsops.rknn-job", "schema_version": 1, "onnx": str(onnx), "rknn": str(rknn),
        "config": {"target_platform": cfg.target_platform, "mean_values": MEAN_VALUES, "std_values": STD_VALUES,
                   "quantized_dtype": "w8a8", "quantized_algorithm": cfg.algorithm, "quantized_method": "channel",
                   "optimization_level": cfg.optimization_level, "auto_hybrid_cos_thresh": cfg.hybrid_cos_thresh},
        "build": {"do_quantization": True, "dataset": str(dataset), "auto_hybrid": cfg.hybrid == "auto",
                  "float_ranges": [list(r) for r in float_ranges]},
        "simulate": {"inputs": [str(p) for p in simulate], "outputs_dir": str(work / "sim")} if simulate else None,
        "accuracy_analysis": ({"inputs": [str(p) for p in analysis_inputs], "output_dir": str(work / "analysis")}
                              if analysis_inputs else None),
        "result": str(work / "result.json"),
    }
    validate(job, "rknn-job")
    return job


def float_ranges(cfg: RknnConfig, onnx_path: Path) -> list[tuple[str, str]]:
    """The [input, output] tensor ranges the RKNN model keeps in float16 (none unless keep_float is 'head')."""
    if cfg.keep_float != "head":
        return []
    import onnx

    from dsops.export.graph import head_tail

    return head_tail(onnx.load(str(onnx_path), load_external_data=False)).ranges


def log_tail(log: Path, n: int = LOG_TAIL) -> str:
    try:
        lines = log.read_text(encoding="utf-8", errors="replace").splitlines()
    except FileNotFoundError:
        return "(no log written)"
    return "\n".join("    " + ln for ln in lines[-n:])


def run_job(job: dict, python: Path, work: Path, timeout_s: int) -> dict:
    """Run the worker on ``job``; returns its validated result dict, or raises DataError."""
    work.mkdir(parents=True, exist_ok=True)
    job_path = work / "job.json"
    atomic_write_json(job_path, job)
    log = work / "rknn.log"
    # -I: the worker's folder (dsops/export) must not shadow modules in the toolkit's environment
    cmd = [str(python), "-I", str(WORKER), str(job_path)]
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    with open(log, "w", encoding="utf-8") as logf:
        proc = subprocess.Popen(cmd, cwd=work, stdout=logf, stderr=subprocess.STDOUT, env=env,
                                start_new_session=True)  # its own process group, so a timeout kills all of it
        try:
            code = proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            raise DataError(f"RKNN conversion did not finish within {timeout_s} s; last lines of the toolkit log:\n"
                            f"{log_tail(log)}", file=str(log),
                            fix="raise --rknn-timeout, or use the faster 'normal' algorithm (mmse is slow)") from None
    result_path = Path(job["result"])
    if not result_path.is_file():
        raise DataError(f"the RKNN worker exited with status {code} without a result; last lines of its log:\n"
                        f"{log_tail(log)}", file=str(log),
                        fix="a crash inside the toolkit (e.g. a segfault) or a broken environment: rebuild it "
                            "with `dsops rknn setup --force` and retry")
    result = json.loads(result_path.read_text(encoding="utf-8"))
    validate(result, "rknn-result", file=result_path)
    if not result["ok"]:
        step = result["failed_step"]
        raise DataError(f"RKNN {step} failed: {result['error']}\n  toolkit {result['toolkit_version']}, "
                        f"last lines of its log:\n{log_tail(log)}", file=str(log), fix=_fix_for(step))
    return result


def _fix_for(step: str | None) -> str:
    return {
        "config": "check the target platform and quantization settings against the toolkit version",
        "load_onnx": "re-export the ONNX model (`dsops export onnx --head rknn`) with a static 1x3xHxW input",
        "build": "an operator the NPU compiler rejects, or an unreadable calibration set; see the log above; "
                 "try the other toolkit version (`dsops rknn setup --version 2.3.2 --env ~/rknn-env-2.3.2`)",
        "export_rknn": "check that the output folder is writable and has space",
        "init_runtime": "the host simulator failed to start; rebuild the environment (`dsops rknn setup --force`)",
        "inference": "the simulator rejected an input; inputs must be (1, 3, imgsz, imgsz) uint8",
        "accuracy_analysis": "rerun without --rknn-analysis; the model itself was converted",
    }.get(step or "", "see the toolkit log above")


def convert(cfg: RknnConfig, python: Path, onnx: Path, rknn: Path, calib: list[Path], work: Path,
            simulate: list[Path], analysis_inputs: list[Path] = ()) -> RknnResult:
    """Quantize ``onnx`` to ``rknn`` on the calibration arrays; simulate ``simulate`` inputs; return the outputs."""
    work.mkdir(parents=True, exist_ok=True)
    dataset = work / "dataset.txt"
    dataset.write_text("".join(f"{Path(p).resolve()}\n" for p in calib), encoding="utf-8")  # read from ``work``
    job = make_job(cfg, onnx, rknn, dataset, work, simulate, list(analysis_inputs), float_ranges(cfg, onnx))
    result = run_job(job, python, work, cfg.timeout_s)
    if len(result["outputs"]) != len(simulate):
        raise DataError(f"the RKNN worker returned {len(result['outputs'])} outputs for {len(simulate)} inputs",
                        file=str(work / "result.json"), fix="rerun; this is a bug in the worker if it repeats")
    settings = {**{k: v for k, v in job["config"].items()}, **{k: v for k, v in job["build"].items()
                                                                if k != "dataset"}}
    if cfg.hybrid != "auto":
        settings.pop("auto_hybrid_cos_thresh")
    settings["keep_float"] = cfg.keep_float
    return RknnResult(rknn=rknn, outputs=[Path(p) for p in result["outputs"]],
                      toolkit_version=result["toolkit_version"], timings_s=result["timings_s"], log=work / "rknn.log",
                      analysis_dir=Path(result["analysis_dir"]) if result.get("analysis_dir") else None,
                      settings=settings)
