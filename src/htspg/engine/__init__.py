"""Many runs: a grid of configurations × seeds split into jobs, and the executors that run them
(in this process, a process pool, or Ray), resuming what a killed sweep left behind."""
