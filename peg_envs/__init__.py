"""MuJoCo peg-in-hole environments driven by insertion primitives (Zhang et al.), and their robot interface.

Importing this package registers the Gymnasium ids below; it imports neither mujoco nor any RL library.
"""

from gymnasium.envs.registration import register

_SIM = "peg_envs.peg_in_hole:PegInHoleEnv"

register(id="PegSquare-v0", entry_point=_SIM, kwargs={"shape": "square"})
register(id="PegTriangle-v0", entry_point=_SIM, kwargs={"shape": "triangle"})
register(id="PegPentagon-v0", entry_point=_SIM, kwargs={"shape": "pentagon"})
# the paper's "tighter square" on which primitives for the tight round peg and connectors are learned
register(id="PegSquareTight-v0", entry_point=_SIM, kwargs={"shape": "square", "clearance": 0.4e-3})
register(id="PegRound-v0", entry_point=_SIM, kwargs={"shape": "round"})
register(id="PegReal-v0", entry_point="peg_envs.real:PegRealEnv")

SIM_ENV_IDS = ("PegSquare-v0", "PegTriangle-v0", "PegPentagon-v0", "PegSquareTight-v0", "PegRound-v0")
