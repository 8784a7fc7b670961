# runner=local (default): the nodes run in threads of this process (Prefect's ThreadPoolTaskRunner), the
# top-level `workers` at once
name: local
