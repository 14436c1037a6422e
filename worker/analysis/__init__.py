"""Curvature of the bimanual constraint manifold and the study's statistics (issue 9).

Pure functions, arrays in and arrays (or JSON-able dicts) out:

- curvature.py: Kretschmann scalar of f(q) = c from J (B, m, n) and H (B, m, n, n), Gauss
  equation, rank handling; autodiff.py: J and H of any torch function.
- constraint_manifold.py: the task constraint X_LR(q) = X0, analytic Lie-bracket route,
  batched (fast); constraint_pinocchio.py: pinocchio kinematic Hessians;
  constraint_autodiff.py: torch autodiff of the 12-entry / 6-D residuals.
- trajectory.py: ``curvature_along_trajectory(q (T, 14), q0 (14,))``.
- correlate.py, bootstrap.py, divergence.py: Pearson/Spearman, rollout-cluster bootstrap,
  KDE + three-way JS with permutation p-value.
- report.py: ``analyze_rollouts(records) -> dict`` (everything for one run); the summary
  across runs is control/comparison.py.
"""
