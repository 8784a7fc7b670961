# runner=processes: the nodes run in `workers` spawned processes of this machine (Prefect's
# ProcessPoolTaskRunner), one node at a time per process
name: processes
