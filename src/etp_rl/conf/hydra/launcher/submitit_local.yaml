# submitit's local executor: the Slurm launcher's code path on this machine, one process per job (for tests and
# dry runs of a cluster sweep). Fields: hydra_plugins.hydra_submitit_launcher.config.LocalQueueConf.
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
timeout_min: 60
cpus_per_task: 1        # the job's torch threads follow it
gpus_per_node: 0
tasks_per_node: 1
mem_gb: null
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
