import sys, time, numpy as np, gymnasium as gym, peg_envs
from peg_envs.scripted import VelocityScriptedPolicy
shape, n, H = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
axes = sys.argv[4] if len(sys.argv) > 4 else "xyz"  # rotation_axes; hyperparams/sac.yml uses "z"
env = gym.make(f"Peg{shape}Velocity-v0", max_primitives=H, rotation_axes=axes)
u = env.unwrapped
pol = VelocityScriptedPolicy.for_env(env)
succ = 0; t=time.time(); fails=[]; lens=[]
for seed in range(1000, 1000+n):
    env.reset(seed=seed); k=0
    while True:
        _, r, term, trunc, info = env.step(pol(u.robot.read_state(), u.true_hole)); k+=1
        if term or trunc: break
    succ += info['is_success']; lens.append(k)
    if not info['is_success']: fails.append((seed, info['exit_reason'], np.round((u.robot.read_state().position-u.true_hole.position)*1e3,2).tolist()))
print(shape, "velocity", f"rotation_axes={axes}", "H", H, "success", succ, "/", n, "mean steps", np.mean(lens), f"{time.time()-t:.1f}s", fails[:5])
