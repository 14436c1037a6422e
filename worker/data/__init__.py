"""Episode datasets on disk (zarr, Diffusion Policy's replay-buffer layout).

Entry points (import the modules; this package imports nothing so `app/` stays light):
- `store.EpisodeStore.create(path, attrs)` / `.open(path, "r"|"a")`, `.append_episode(data, attrs)`
  (atomic per episode), `.episode(i)`, `.episode_attrs(i)`, `.update_episode_attrs(i, ...)`
- `views.first_n / random_n / select(parent, ..., exclude=...)` -> `EpisodeView`;
  `ViewSpec` (JSON) reopens a store or view, e.g. inside DataLoader workers
- `sampler.PolicyWindowDataset(source, WindowSpec(...))`: padded training windows, lazy images
- `synthetic.fill_store(store, n, seed)`: smooth scripted-like episodes for tests and benches
"""
