"""The env docstrings: Gymnasium's MuJoCo layout (Description, Action Space, Observation Space, Rewards, Starting
State, Episode End, Arguments, Version History) as reST rubrics, and valid reST (docutils parses them without a
warning, with Sphinx's cross-reference roles stubbed)."""

import inspect

import pytest
from docutils import nodes, utils
from docutils.core import publish_doctree
from docutils.parsers.rst import roles

from peg_envs import config
from peg_envs.peg_in_hole import PegInHoleEnv
from peg_envs.real import PegRealEnv
from peg_envs.task import PegTask
from peg_envs.velocity import PegVelocityEnv
from peg_envs.wrappers import DiscretePrimitives

LAYOUT = ["Description", "Action Space", "Observation Space", "Rewards", "Starting State", "Episode End", "Arguments",
          "Version History"]


def _sphinx_role(name, rawtext, text, lineno, inliner, options=None, content=None):
    return [nodes.literal(rawtext, utils.unescape(text))], []


for _role in ("class", "mod", "meth", "func", "attr", "data", "exc", "obj"):
    roles.register_local_role(_role, _sphinx_role)


def _problems(text):
    doctree = publish_doctree(text, settings_overrides={"report_level": 5, "halt_level": 5})
    return [str(m.astext()) for m in doctree.findall(nodes.system_message) if m["level"] >= 2]


@pytest.mark.parametrize("obj", [PegInHoleEnv, PegVelocityEnv, PegRealEnv, DiscretePrimitives, PegTask,
                                 config.PrimitiveConfig, config.SceneConfig, config.RenderConfig, config.Setting])
def test_docstring_is_valid_rest(obj):
    assert _problems(inspect.getdoc(obj)) == []


@pytest.mark.parametrize("env", [PegInHoleEnv, PegVelocityEnv, PegRealEnv, DiscretePrimitives])
def test_env_docstring_has_gymnasiums_layout(env):
    doc = inspect.getdoc(env)
    rubrics = [line.removeprefix(".. rubric:: ") for line in doc.splitlines() if line.startswith(".. rubric:: ")]
    assert rubrics == LAYOUT
