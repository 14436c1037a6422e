"""Diffusion Policy (CNN U-Net variant) in plain torch: configs, training, checkpoints, inference.

Entry points (import the modules; this package imports nothing so `app/` stays light):
- `config.make_config(preset, overrides)`: presets `smoke`, `cpu`, `paper`; `ConfigError.field`
- `train.train_policy(cfg, source, run_dir, dataset_id=, on_progress=, should_cancel=)`
  -> `TrainResult`; resumes from `run_dir/checkpoints/step_*`; metrics in `run_dir/metrics.jsonl`
- `checkpoint.read_checkpoint / load_policy / list_checkpoints`; `policy.SpecMismatch`
- `infer.PolicyRunner.from_checkpoint(path, expected_spec=)`.predict(last 2 obs) -> (16, 16)
"""
