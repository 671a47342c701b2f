"""``pgnss run``: data set loading (``dataset``), the stages (``stages``), the run folder
(``outputs``) and the pipeline that strings them together (``run``)."""

from .dataset import Dataset, cache_dir, load_dataset, read_city_model, simulated_dataset
from .run import RunPipeline, RunResult
from .stages import Stages

__all__ = ["Dataset", "load_dataset", "simulated_dataset", "read_city_model", "cache_dir", "RunPipeline",
           "RunResult", "Stages"]
