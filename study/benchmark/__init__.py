"""The simulation benchmark (SPEC §3, issue 5): PECAN vs its ablations and baselines, run by seed.

- `envs`: where the data set and the seeded training-set selection come from (`EnvProvider`);
- `evaluate`: the five metrics of one model on the full trajectory set;
- `runner`: jobs, worker processes, resumable CSV; `store`: the CSV and its JSON sidecar;
- `dask_backend`: the same jobs on a Dask cluster (`--scheduler local|tcp://HOST:PORT`);
- `summary`: mean ± SE, ANOVA, Tukey HSD and the paper's directions; `cli_support`: the command.
"""
