"""The ``fitrl run`` pipeline: its config schema (:mod:`~fitrl.pipeline.config`), the six stages
(:mod:`~fitrl.pipeline.stages`), the stages as a job graph (:mod:`~fitrl.pipeline.jobs`), the
end-of-run summary (:mod:`~fitrl.pipeline.summary`) and :func:`~fitrl.pipeline.run.run_pipeline`.

The layer above :mod:`fitrl.report`; :mod:`fitrl.cli` parses arguments and calls it.
"""

from fitrl.pipeline.config import RunConfig, load_run_config, load_saved_run_config, training_runs, validate_run_config
from fitrl.pipeline.jobs import ORDERS, TAIL, PipelineJob, pipeline_jobs, run_job, run_parallel
from fitrl.pipeline.run import run_pipeline
from fitrl.pipeline.stages import STAGE_FUNCS, STAGES, StageLog
from fitrl.pipeline.summary import print_summary

__all__ = ["ORDERS", "STAGES", "STAGE_FUNCS", "TAIL", "PipelineJob", "RunConfig", "StageLog", "load_run_config",
           "load_saved_run_config", "pipeline_jobs", "print_summary", "run_job", "run_parallel", "run_pipeline",
           "training_runs", "validate_run_config"]
