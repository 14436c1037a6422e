"""Policy evaluation (issue 7): rollouts, per-trial records, outcome and constraint statistics.

Entry point: `worker.evaluation.evaluate.evaluate(policy_factory(...), n_trials, seed,
processes, out_dir, ...) -> RunSummary`. Modules: policies (the Policy interface, checkpoint
policy, factories), baselines (scripted demonstrator, hold), rollout (one trial), record (trial
artifacts), parallel (process pool), constraint (X_LR knot errors), outcomes (counts, Wilson),
stats (Wilson interval). Nothing heavy is imported here.
"""
