# runner=dask: the nodes run in the worker processes of a Dask cluster (prefect-dask's DaskTaskRunner), one
# node at a time per process
name: dask
n_workers: ${workers}   # processes of the local cluster the run starts (and stops); default: the top-level workers
address: null           # tcp://host:port of an existing Dask scheduler instead (n_workers unused); its workers
                        # need this checkout's environment and must see the state directory at the same path
