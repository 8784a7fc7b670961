"""Prefect flows of Marionette: ``train`` (the DAG), ``table``, ``bench``, ``compare``, ``cache``.
Importing this package changes nothing; ``flows.env.configure()`` points Prefect's state under the
working directory before Prefect is imported, so a fresh directory is a cold start."""
