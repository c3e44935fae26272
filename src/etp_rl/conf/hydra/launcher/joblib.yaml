# Local parallel sweeps: `python -m etp_rl.train -m hydra/launcher=joblib hydra.launcher.n_jobs=2 seed=0,1 ...`
# (hydra-joblib-launcher; fields: hydra_plugins.hydra_joblib_launcher.config.JobLibLauncherConf).
# Each job caps its torch threads at (CPU cores // n_jobs) unless `num_threads` is set (docs/scale.md).
_target_: hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher
n_jobs: 2               # jobs running at once (-1: one per core)
backend: loky           # one process per job
prefer: processes
require: null
verbose: 0
timeout: null
pre_dispatch: 2*n_jobs
batch_size: auto
temp_folder: null
max_nbytes: null
mmap_mode: r
