"""Running sweeps: sample directions (:mod:`.directions`) and the batch runner (:mod:`.runner`)."""
from pipeline.mechanics.directions import planar, sample_directions, section, spatial
from pipeline.sweep.runner import RunSummary, check_out_dir, make_batches, run_batch, run_sweep

__all__ = ["RunSummary", "check_out_dir", "make_batches", "planar", "run_batch", "run_sweep",
           "sample_directions", "section", "spatial"]
