# The jobs as Ray tasks (`pip install -e .[ray]`; docs/scaling.md "Running on a Ray cluster"): one per world or
# patrol loop (acquire), one per episode (drive). acquire.workers / drive.workers > 0 caps the tasks in
# flight (0: as many as the cluster takes). Outputs are those of `executor=local`.
kind: ray
ray:
  address: ""       # "": start a Ray on this machine; auto: the cluster `ray start` joined here;
                    # ray://<head>:10001: a cluster's Ray Client port, from a machine outside it
  num_cpus: 1.0     # CPUs each task reserves (one simulator keeps one core busy)
  max_retries: 3    # runs again of a task whose worker process or node died
