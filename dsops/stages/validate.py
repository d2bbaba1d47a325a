"""Check a manifest against the files on disk (images present, same bytes and size, valid boxes) and gate on it."""
from __future__ import annotations

from pathlib import Path

from dsops.core.errors import DataError

KIND = "validate"
INPUTS = ("manifest",)
OUTPUTS = {"report": "report.json"}
PARAMS_SCHEMA = "stage-validate"
DESCRIPTION = "re-check a manifest's images and boxes; fail when errors (or warnings) pass the limits"


def run(params: dict, inputs: dict[str, Path], outputs: dict[str, Path], *, context) -> dict:
    from dsops.core.manifest import Manifest
    from dsops.ingest.validate import validate_manifest

    manifest = Manifest.read(inputs["manifest"])
    report = validate_manifest(manifest, progress=context.show_progress,
                               **{k: params[k] for k in ("decode",) if k in params})
    max_errors, max_warnings = params.get("max_errors", 0), params.get("max_warnings")
    if report.errors > max_errors or (max_warnings is not None and report.warnings > max_warnings):
        # The gate fails the stage, so its report is not kept: the message carries what the report would say.
        limits = f"max_errors {max_errors}" + (f", max_warnings {max_warnings}" if max_warnings is not None else "")
        raise DataError(f"validation found {report.errors} errors and {report.warnings} warnings ({limits}):\n"
                        + report.summary(), file=str(inputs["manifest"]),
                        fix=f"see `dsops validate {inputs['manifest']}`; fix the data and re-ingest, "
                            "or raise the limits in the stage params")
    report.write(outputs["report"])
    context.log.info("%s", report.summary())
    counts = report.counts()
    return {"manifest_version": manifest.version, "images": counts["images"]["seen"],
            "errors": report.errors, "warnings": report.warnings, "quarantined": counts["images"]["quarantined"]}
