"""RKNN conversion worker: runs INSIDE the isolated RKNN Toolkit 2 environment, never in dsops' own.

    python -I rknn_worker.py JOB.json

It imports only the standard library, numpy and rknn (no dsops: that environment has numpy 1.26 and none of
dsops' dependencies). It converts the ONNX model, evaluates it in the toolkit's host simulator (which only works
in the process that called build()), saves the simulator's raw outputs as .npz files, and writes a result JSON.
The main process post-processes those outputs with dsops.inference, so the simulator, ONNX Runtime and the board
share one post-processing code path.

Toolkit calls report failure two ways: some return -1 (after logging the reason), some raise. Both end the job with
``ok: false``, the failing step and the message; the main process turns that into a DataError with the log tail.
Exit status: 0 converted, 1 a step failed (result written), 2 the job file itself is unusable.
"""
import json
import os
import sys
import time
import traceback

RESULT_KIND = "dsops.rknn-result"
SCHEMA_VERSION = 1


class StepFailed(Exception):
    def __init__(self, step, message):
        super().__init__(message)
        self.step, self.message = step, message


def _write_json(path, obj):
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(obj, f, indent=2)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _toolkit_version():
    try:
        from importlib.metadata import version
        return version("rknn-toolkit2")
    except Exception:  # an odd install without metadata: the result says "unknown" rather than failing the job
        return "unknown"


def _call(step, timings, fn, *args, **kwargs):
    """Run a toolkit call; a non-zero return or an exception becomes StepFailed naming the step."""
    t = time.monotonic()
    try:
        ret = fn(*args, **kwargs)
    except Exception as e:  # the toolkit raises bare Exception/ValueError with its own log text
        text = str(e).strip()
        raise StepFailed(step, text.splitlines()[-1] if text else type(e).__name__) from e
    finally:
        timings[step] = round(time.monotonic() - t, 3)
    if isinstance(ret, int) and ret != 0:
        raise StepFailed(step, "returned %d (the toolkit's log above says why)" % ret)
    return ret


def run(job):
    import numpy as np
    from rknn.api import RKNN

    timings = {}
    result = {"kind": RESULT_KIND, "schema_version": SCHEMA_VERSION, "ok": False, "failed_step": None,
              "error": None, "toolkit_version": _toolkit_version(), "numpy_version": np.__version__,
              "python": sys.version.split()[0], "timings_s": timings, "rknn": None, "outputs": [],
              "analysis_dir": None}
    verbose = bool(job.get("verbose", False))
    rknn = RKNN(verbose=verbose)
    try:
        cfg = job["config"]
        config = dict(mean_values=cfg["mean_values"], std_values=cfg["std_values"],
                      target_platform=cfg["target_platform"], quantized_dtype=cfg["quantized_dtype"],
                      quantized_algorithm=cfg["quantized_algorithm"], quantized_method=cfg["quantized_method"],
                      optimization_level=cfg["optimization_level"],
                      auto_hybrid_cos_thresh=cfg.get("auto_hybrid_cos_thresh", 0.98))
        _call("config", timings, rknn.config, **config)
        _call("load_onnx", timings, rknn.load_onnx, model=job["onnx"])
        build = job["build"]
        if build.get("float_ranges"):
            # hybrid quantization: step 1 writes <model>.model/.data/.quantization.cfg into the working folder with
            # the named [input, output] ranges in float16; step 2, on a fresh object, builds from those files
            _call("build", timings, rknn.hybrid_quantization_step1, dataset=build["dataset"], proposal=False,
                  custom_hybrid=build["float_ranges"])
            rknn.release()
            stem = os.path.splitext(os.path.basename(job["onnx"]))[0]
            rknn = RKNN(verbose=verbose)
            _call("config", timings, rknn.config, **config)
            _call("build", timings, rknn.hybrid_quantization_step2, model_input=stem + ".model",
                  data_input=stem + ".data", model_quantization_cfg=stem + ".quantization.cfg")
        else:
            _call("build", timings, rknn.build, do_quantization=build["do_quantization"], dataset=build["dataset"],
                  auto_hybrid=build.get("auto_hybrid", False))
        _call("export_rknn", timings, rknn.export_rknn, job["rknn"])
        result["rknn"] = job["rknn"]
        sim = job.get("simulate")
        analysis = job.get("accuracy_analysis")
        if sim or analysis:
            _call("init_runtime", timings, rknn.init_runtime)  # no target: the host simulator (never adb)
        if sim:
            os.makedirs(sim["outputs_dir"], exist_ok=True)
            t = time.monotonic()
            for i, path in enumerate(sim["inputs"]):
                x = np.load(path)  # (1, 3, H, W) uint8, exactly what the board camera path feeds after letterbox
                outs = _call("inference", {}, rknn.inference, inputs=[x], data_format="nchw")
                if outs is None:
                    raise StepFailed("inference", "returned None for %s (the toolkit's log above says why)" % path)
                out_path = os.path.join(sim["outputs_dir"], "%04d.npz" % i)
                np.savez(out_path, *[np.asarray(o, dtype=np.float32) for o in outs])
                result["outputs"].append(out_path)
            timings["inference"] = round(time.monotonic() - t, 3)
        if analysis:
            _call("accuracy_analysis", timings, rknn.accuracy_analysis, inputs=analysis["inputs"],
                  output_dir=analysis["output_dir"])
            result["analysis_dir"] = analysis["output_dir"]
        result["ok"] = True
    except StepFailed as e:
        result["failed_step"], result["error"] = e.step, e.message
        # the full chain goes to the log (the main process shows its tail); the result keeps the last line
        traceback.print_exc(file=sys.stdout)
    finally:
        rknn.release()
    return result


def main(argv):
    if len(argv) != 2:
        print("usage: rknn_worker.py JOB.json", file=sys.stderr)
        return 2
    try:
        with open(argv[1], encoding="utf-8") as f:
            job = json.load(f)
    except (OSError, ValueError) as e:
        print("cannot read job file %s: %s" % (argv[1], e), file=sys.stderr)
        return 2
    result = run(job)
    _write_json(job["result"], result)
    sys.stdout.flush()
    return 0 if result["ok"] else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
