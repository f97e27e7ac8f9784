# A local Ray started inside the sweep (hydra-ray-launcher, the `ray` extra; build its own venv with
# `make ray-venv`, docs/clusters.md): hydra/launcher=ray_local. It extends the plugin's `ray` preset with
# what a workstation or a CI runner wants. To use a running Ray instead, start from hydra/launcher=ray:
# hydra.launcher.ray.init.address=auto +hydra.launcher.ray.init.object_store_memory=null
defaults:
  - ray
  - _self_

ray:
  init:
    address: null              # null: start a local Ray in the sweep's process, stopped when it exits
    num_cpus: null             # CPUs Ray may use (null: all of this machine's)
    include_dashboard: false   # no dashboard process, no port 8265
  remote:
    num_cpus: 1                # per job: the simulation is single-threaded
