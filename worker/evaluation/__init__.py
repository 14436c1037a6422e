"""Policy evaluation (issue 7): rollouts, per-trial records, outcome and constraint statistics.

Entry point: `worker.evaluation.evaluate.evaluate(policy_factory(...), n_trials, seed,
processes, out_dir, world=..., ...) -> RunSummary`. Modules: interface (the Policy interface),
policies (checkpoint policy, factory), baselines (scripted demonstrator, hold), rollout (one
trial in a `WorldConfig`), record (trial artifacts), parallel (process pool), constraint (X_LR
knot errors), outcomes (counts, Wilson), stats (Wilson interval). Nothing heavy is imported
here.
"""
