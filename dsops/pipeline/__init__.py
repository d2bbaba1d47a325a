"""The staged pipeline runner behind `dsops run`: load and check a pipeline YAML, skip unchanged stages, run the
rest with staged outputs, record everything in a lock file. The stage contract is in dsops/stages/__init__.py."""
from dsops.pipeline.runner import RunResult, StageResult, run_pipeline
from dsops.pipeline.spec import Pipeline, Stage, load_pipeline

__all__ = ["load_pipeline", "run_pipeline", "Pipeline", "Stage", "RunResult", "StageResult"]
