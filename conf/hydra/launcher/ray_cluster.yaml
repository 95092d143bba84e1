# @package hydra.launcher
# Hydra's Ray launcher (pip install -e ".[cluster]"): each job of a multirun is a Ray task.
#   python -m pipeline.train -m hydra/launcher=ray_cluster algo=ppo,ddpg shaping=none,lyapunov seed=0,1,2
# RAY_ADDRESS unset: a new local Ray is started in this process; "auto" joins the `ray start --head` on this
# machine; ray://<head>:10001 joins a cluster. On a cluster give every node the same paths: an MLflow
# server (tracking.uri=http://<host>:5000) and a shared artifacts_dir (absolute), since a task runs
# wherever Ray places it.
defaults:
  - ray
  - _self_

ray:
  init:
    address: ${oc.env:RAY_ADDRESS,local}
    # the plugin (1.2.2) sets a 75 MB object store unless the key is given, and Ray 2.x refuses any
    # object_store_memory when joining a running cluster: null keeps Ray's own default in both cases
    object_store_memory: null
  remote:
    num_cpus: 1   # one job per core (train.torch_threads is 1)
