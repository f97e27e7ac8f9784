# SLURM through hydra-submitit-launcher (the `cluster` extra): one array job per sweep, one task per run, same sweep layout.
# Select with hydra/launcher=slurm; every key below is a knob: hydra.launcher.partition=cpu hydra.launcher.timeout_min=30 ...
# (hydra/launcher=submitit_slurm is the plugin's own preset with its defaults; this file extends it, see docs/experiments.md).
# Run for real on a one-node SLURM (scripts/slurm-local.sh, tests/test_cluster.py): docs/clusters.md. Without accounting
# (no sacct) a task killed before it writes its result makes the sweep wait: put a `timeout` around the sweep.
defaults:
  - submitit_slurm
  - _self_

partition: null            # sbatch --partition (null = the cluster's default partition)
account: null              # sbatch --account
qos: null                  # sbatch --qos
timeout_min: 20            # [min] per task (sbatch --time): one 20 s run takes a few seconds; raise for long horizons
cpus_per_task: 1           # the simulation is single-threaded
mem_gb: 2                  # [GB] per task
nodes: 1
tasks_per_node: 1
array_parallelism: 128     # at most this many tasks of the array run at once (sbatch --array=...%N)
max_num_timeout: 0         # no automatic re-submission: a timed-out run is reported as incomplete; rerun with --resume
setup: null                # shell lines run before the task, e.g. ["module load python/3.11", "source .venv/bin/activate"]
additional_parameters: {}  # any other sbatch option, e.g. {mail-type: END, mail-user: me@example.org}
submitit_folder: ${hydra.sweep.dir}/.submitit/%j   # submitit's pickles and the tasks' stdout/stderr logs
