# Where the fan-out stages (acquire, drive) run their jobs. `local`: this machine's processes
# (acquire.workers, drive.workers). `executor=ray`: Ray tasks (docs/scaling.md "Running on a Ray cluster").
# No output depends on the executor: the same parameters give the same bags and drive results.
kind: local
