# @package hydra.launcher
# EXAMPLE for a real SLURM cluster: copy it (e.g. to conf/hydra/launcher/mysite.yaml) and
# fill in your site's values; not used by the tests. Every field can also be set on the command
# line, e.g. `hydra.launcher.partition=gpu hydra.launcher.additional_parameters.account=proj123`.
#
#   cdpr sweep -m experiment=paper_ik31 hydra/launcher=slurm_cluster \
#       hydra.launcher.additional_parameters.account=MYPROJECT results_root=/shared/project/cdpr/results
#
# Each Hydra job becomes one task of a job array (sbatch --array=0-(N-1)%array_parallelism);
# the sweeping process stays alive until all tasks are done (run it in tmux/screen or in a small
# long sbatch job). See docs/cluster.md ("Hydra launcher configuration").
defaults:
  - submitit_slurm

# --partition: `sinfo -s` lists them. Keep CPU-only sweeps (e.g. the Newton scoring) off GPU
# partitions.
partition: gpu
# --qos, if your site uses one (`sacctmgr show assoc user=$USER format=account,partition,qos`).
qos: null

# One Hydra job = one SLURM task on one node. Training a bundle of small MLPs wants one GPU,
# a few cores for data loading and Newton scoring, and a little memory.
nodes: 1
tasks_per_node: 1
cpus_per_task: 4
mem_gb: 16
# Generic resources: either gpus_per_node (--gpus-per-node) or gres (--gres=gpu:<type>:<n>)
# where the site names GPU types (`sinfo -o "%P %N %G"`). Set model.device=cuda for the jobs.
gpus_per_node: null
gres: gpu:1

# --time in minutes: a realistic limit plus a margin (shorter requests start sooner).
# A task over its limit is killed; jobs are idempotent, so relaunching the sweep redoes only
# the jobs that were not done.
timeout_min: 240
# SIGUSR2 this many seconds before the limit (--signal); no checkpoint/requeue (max_num_timeout 0).
signal_delay_s: 120
max_num_timeout: 0

# Not more than this many tasks of one array run at once (the %P of --array). Be a good citizen
# on shared partitions; with the Optuna sweeper at most n_jobs tasks run per batch anyway.
array_parallelism: 32

# Options without a field of their own go to sbatch as --KEY=VALUE.
additional_parameters:
  account: MYPROJECT            # --account (most sites require one)
  # mail-type: END,FAIL
  # mail-user: me@example.org
  # constraint: a100            # also a field of its own (constraint:)

# Everything submitit writes (pickled tasks, sbatch scripts, results, per-task stdout/stderr)
# goes next to the results: hydra.sweep.dir is results_root/<name>/hydra. It MUST be on a
# filesystem shared by the login and the compute nodes (home/project/scratch), never /tmp.
submitit_folder: ${hydra.sweep.dir}/.submitit/%j

# The interpreter of the tasks. null: the sweeping process's sys.executable, which must exist
# at the same path on the compute nodes (a venv on the shared filesystem). Otherwise give a
# command, e.g. python: "apptainer exec --nv /shared/images/cdpr.sif python".
python: null

# Lines run in the sbatch script before srun starts the task.
setup:
  - module purge
  - module load python/3.11 cuda/12.4              # site dependent; drop if not needed
  - source /shared/project/cdpr/cdpr-sweep/.venv/bin/activate
  - export OMP_NUM_THREADS=\${SLURM_CPUS_PER_TASK:-1} MKL_NUM_THREADS=\${SLURM_CPUS_PER_TASK:-1}
  # Node-local scratch for temporary files (site dependent: $TMPDIR, $SLURM_TMPDIR, /scratch/$USER).
  - export TMPDIR=\${SLURM_TMPDIR:-\${TMPDIR:-/tmp}}

name: cdpr-${name}
