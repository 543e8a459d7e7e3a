# @package hydra.launcher
# Hydra's submitit SLURM launcher on the throwaway local cluster (scripts/slurm-local up):
# one node, partition `debug`, 2 CPUs on the test machine. Each Hydra job is one task of a
# SLURM job array; at most `array_parallelism` tasks run at once.
#
#   cdpr sweep -m experiment=smoke hydra/launcher=local_slurm
#
# See conf/hydra/launcher/slurm_cluster.yaml for a real cluster and docs/cluster.md.
defaults:
  - submitit_slurm

partition: debug
# One core and a little memory per task: two tasks fit the 2-CPU test node side by side.
cpus_per_task: 1
mem_gb: 2
tasks_per_node: 1
nodes: 1
# --time of every task (minutes); a smoke job takes seconds.
timeout_min: 10
# Not more than this many tasks of an array run at once (sbatch --array=0-N%P).
array_parallelism: 2
# Pickled tasks, sbatch scripts, results and stdout/stderr of every task, in the sweep folder
# (results/<name>/hydra/.submitit/<job id>), so it lands where the results are.
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
# python: null  -> submitit runs the tasks with sys.executable (the venv of the sweeping process).
python: null
# No checkpoint/requeue on time-out (jobs are idempotent: relaunch the sweep instead).
max_num_timeout: 0
signal_delay_s: 30
name: cdpr-${name}
# Keep torch and BLAS to the CPUs SLURM gave the task (the local node has no CPU binding).
setup:
  - export OMP_NUM_THREADS=\${SLURM_CPUS_PER_TASK:-1} MKL_NUM_THREADS=\${SLURM_CPUS_PER_TASK:-1}
