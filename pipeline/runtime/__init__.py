"""What every stage runs on: the command line, the configuration and its schema, errors, monitoring,
progress bars, atomic writes, CSV tables and the worker pool."""
