# python -m flows.train task=place robot=panda
# One plugin per node kind; every option of a plugin lives in its group's YAML.
defaults:
  - task: place
  - robot: panda
  - capture: sim
  - prompter: template
  - video: sim
  - interpolator: flow
  - depth: sim
  - segmenter: color
  - mesh: rgbd
  - tracker: icp
  - filter: trajectory
  - policy: spot
  - grasp: antipodal
  - evaluator: sim
  - oracle: none                # an ablation preset: one real stage swapped for its oracle (conf/oracle)
  - runner: local               # where the nodes run: threads here (local), processes here (processes), a Dask cluster's (dask)
  - _self_

state_dir: ${oc.env:MARIONETTE_HOME,.marionette}   # cache and artifacts; a fresh directory is a cold start
workers: 2                     # nodes run at once: threads (runner=local), processes (runner=processes), local Dask workers (runner=dask)
check_truth: false             # true: any plugin but the sim stand-ins that reads a truth field fails the run
interpolation_factor: 2        # 16 -> 32 fps
calibrate:
  max_depth: 5.0               # metres; farther calibrated depth is treated as invalid
  grid: 6                      # control points per side of the smooth scale map (0: the seed's one scale)
  trim: 0.3                    # share of worst-fitting pixels dropped (edges, what moved); 0: plain fit
keyframes:                     # SPOT's: a new keyframe when the object moved or turned this much
  trans: 0.05
  rot_deg: 20.0
  still: 0.001                 # metres per frame (smoothed track) below which the object counts as stopped
  smooth: 9                    # frames the speed is averaged over (tracking jitter is not motion)
eval:                          # what any evaluator runs (the evaluator's own options: conf/evaluator)
  episodes: 20                 # held-out initial scenes, never among the demo scenes
  seed: 0                      # another seed draws another set of held-out scenes
  record_video: true           # one rollout video (the first episode) goes to MLflow
mlflow:
  tracking_uri: sqlite:///mlflow.db
  experiment: marionette

hydra:
  job:
    chdir: false
  callbacks:
    failed_jobs:                 # a job failing on bad input does not stop the sweep; it ends with exit 2
      _target_: flows.sweep.FailedJobs
    sweep_state:                 # the MLflow parent run and one Prefect server, made before any job starts
      _target_: flows.sweep.SweepState
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}-${task.name}-${robot.label}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
