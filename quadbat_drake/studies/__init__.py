"""The lab bench: the studies that fly many runs, on one Dask runner.

- runner.py: the runner (a LocalCluster or a scheduler's address,
  records streamed to a file, resume checked, failed tasks as records);
- envelope.py: the throw envelope's cases;
- campaign.py: the envelope campaign, its records and summary;
- accuracy.py: the paper's throw and Table 2's targets over many seeds;
- sensitivity.py: the model error, one world parameter at a time;
- smith_ablation.py: the Smith predictor against the radio delay;
- juggling_evaluation.py: the juggling evaluation's runs and records;
- juggling_limits.py: the lowest racket COR juggled, and its bounds.
"""
