import math, sys, time, json, numpy as np, gymnasium as gym, peg_envs
from peg_envs.wrappers import DiscretePrimitives
from peg_envs.scripted import DiscreteScriptedPolicy
shape, n, H = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
pk = json.loads(sys.argv[4]) if len(sys.argv) > 4 else {}
ek = json.loads(sys.argv[5]) if len(sys.argv) > 5 else {}
env = gym.make(f"Peg{shape}Discrete-v0", max_primitives=H, **ek)
w = env
while not isinstance(w, DiscretePrimitives): w = w.env
u = env.unwrapped
pol = DiscreteScriptedPolicy.for_env(env, **pk)
succ = 0; t=time.time(); fails=[]
for seed in range(1000, 1000+n):
    env.reset(seed=seed)
    while True:
        a = pol(u.robot.read_state(), u.true_hole)
        _, r, term, trunc, info = env.step(a)
        if term or trunc: break
    succ += info['is_success']
    if not info['is_success']: fails.append(seed)
print(shape, "H", H, pk, ek, "success", succ, "/", n, f"{time.time()-t:.1f}s", fails[:10])
