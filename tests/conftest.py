import torch as th

# Two cores shared by pytest, subprocess servers and VecEnv workers: torch's intra-op threads only
# oversubscribe them (measured: 300 training steps took 2.2 s with one thread, 16 s with two).
th.set_num_threads(1)
