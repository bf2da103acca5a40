"""The exploratory SAC runs on PegSquareVelocity-v0 behind results/baselines/sac_exploration.txt (session 2026-12-17):
SB3 SAC with sac.yml's values, training seed 100, evaluation seeds 40000-40009 (every 10,000 steps) and 40000-40029
(final). Arguments: name steps gamma axes("6" | "4" = vx vy vz wz) shaping_scale(per cm, 0 = none) [buffer_size
[shaping_gamma [reward_to_go_discount [reward_scale]]]]. Run F, the one that learned:
    python sac_exploration.py F_scaled_4d 60000 0.95 4 1.0 10000 1.0 0.95 0.001
Its wrappers are now env keywords and yml entries (rotation_axes, reward_to_go_discount, ScaleReward,
PotentialShaping); benchmarks/baseline_pilots.py's variant shaped_scaled_4d reruns it through the table's pipeline."""
import sys, time, collections, json
import gymnasium as gym, numpy as np, torch, peg_envs
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from peg_envs.wrappers import PotentialShaping

torch.set_num_threads(1)
name, steps, gamma, axes, scale = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4], float(sys.argv[5])
seed = 100

class Axes(gym.ActionWrapper):
    def __init__(self, env, keep):
        super().__init__(env); self.keep = keep
        self.action_space = gym.spaces.Box(-1, 1, (len(keep),), np.float32)
    def action(self, a):
        full = np.zeros(6, np.float32); full[self.keep] = a; return full

KEEP = {"6": [0, 1, 2, 3, 4, 5], "4": [0, 1, 2, 5], "3": [0, 1, 2]}[axes]

class DiscountedToGo(gym.Wrapper):
    def __init__(self, env, g):
        super().__init__(env); self.g = g
    def step(self, a):
        o, r, te, tr, info = self.env.step(a)
        if info["is_success"]:
            u = self.env.unwrapped; left = u.max_steps - u._n_primitives
            r = r / (1 + left) * (1 - self.g ** (left + 1)) / (1 - self.g)
        return o, r, te, tr, info

TOGO = float(sys.argv[8]) if len(sys.argv) > 8 else 1.0
BASE_SCALE = float(sys.argv[9]) if len(sys.argv) > 9 else 1.0

def make(shaped=True):
    env = gym.make("PegSquareVelocity-v0")
    if TOGO < 1.0:
        env = DiscountedToGo(env, TOGO)
    if BASE_SCALE != 1.0:
        from peg_envs.wrappers import ScaleReward
        env = ScaleReward(env, BASE_SCALE)
    if scale > 0 and shaped:
        env = PotentialShaping(env, scale=scale, gamma=float(sys.argv[7]) if len(sys.argv) > 7 else gamma)
    return Axes(env, KEEP)

class Log(BaseCallback):
    def __init__(self):
        super().__init__(); self.ends = collections.Counter(); self.succ = []; self.t0 = time.time()
    def _on_step(self):
        for info, done in zip(self.locals["infos"], self.locals["dones"]):
            if done:
                d = info.get("detail", ""); kind = info["exit_reason"] + (":" + d.split()[1] if d else "")
                if info["is_success"]: kind = "success"
                self.ends[kind] += 1; self.succ.append(info["is_success"])
                if "left" in kind and self.ends[kind] <= 3: print("  left:", d, "after", info["n_primitives"], "steps", flush=True)
        if self.num_timesteps % 10000 == 0:
            rate = evaluate(self.model, 10)
            print(f"{name} {self.num_timesteps} train_succ_last50={np.mean(self.succ[-50:]) if self.succ else 0:.2f} "
                  f"eval={rate:.2f} ends={dict(self.ends)} {time.time()-self.t0:.0f}s", flush=True)
            self.ends.clear()
        return True

def evaluate(model, n):
    env = make(shaped=False); ok = 0
    for s in range(n):
        obs, _ = env.reset(seed=40_000 + s)
        while True:
            a, _ = model.predict(obs, deterministic=True)
            obs, r, te, tr, info = env.step(a)
            if te or tr: break
        ok += info["is_success"]
    return ok / n

env = make()
model = SAC("MlpPolicy", env, learning_rate=3e-4, buffer_size=int(sys.argv[6]) if len(sys.argv) > 6 else 10000,
            batch_size=128, gamma=gamma, learning_starts=1000, tau=0.005, ent_coef="auto",
            policy_kwargs=dict(net_arch=[128, 128], activation_fn=torch.nn.ReLU),
            replay_buffer_kwargs=dict(handle_timeout_termination=False), seed=seed, verbose=0)
model.learn(steps, callback=Log())
model.save(f"{name}.zip")
print(name, "final eval 30:", evaluate(model, 30))
