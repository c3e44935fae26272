# Slurm sweeps, one job per sweep point: `python -m etp_rl.train -m hydra/launcher=submitit_slurm
#   hydra.launcher.partition=<p> stage=rft init_from=... seed=0,1,2 rft.loss.kl_to_ref_coeff=0,0.04`
# (hydra-submitit-launcher; fields: hydra_plugins.hydra_submitit_launcher.config.SlurmQueueConf; sbatch names).
# Per job: 1 GPU, 8 CPU cores (the job's torch threads follow cpus_per_task), 4 h. docs/scale.md has the recipes.
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
timeout_min: 240        # wall time per job (minutes)
cpus_per_task: 8        # CPU cores per job: the simulators, map and expert run here
gpus_per_node: 1        # GPUs per job (the planner, losses and optimiser; device=auto picks it)
tasks_per_node: 1       # 1 process per job; for DDP inside a job use torchrun in a setup line instead
mem_gb: 64
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
partition: null         # your cluster's GPU partition
qos: null
comment: null
constraint: null        # e.g. a100|h100
exclude: null
gres: null              # e.g. gpu:1 where the cluster wants --gres instead of --gpus-per-node
cpus_per_gpu: null
gpus_per_task: null
mem_per_gpu: null
mem_per_cpu: null
account: null
signal_delay_s: 120
max_num_timeout: 0      # re-queues after a timeout; a re-queued job needs resume=true with a fixed hydra.sweep.dir
additional_parameters: {}
array_parallelism: 256  # sweep jobs running at once
setup: null             # shell lines before the job, e.g. ["source .venv/bin/activate"]
