"""Each config default is written once.

The rule: a schema dataclass (``blend_rl/config.py``, ``blend_rl/neural/config.py``, ``blend_rl/drum/config.py``)
holds every key's default and its comment (``#:`` lines above the field, which ``train.py --help`` shows); a
``conf/<group>/<option>.yaml`` file sets only what that option changes from what it starts from (its schema, or the
option file it extends, e.g. ``env/taxi_noisy`` from ``env/taxi``), each line with its own comment why; an
experiment file sets only what it changes in the groups it selects. So a line that restates the value it would
have without it is refused, and so is a schema default that every option starting from that schema overrides (a
default no config ever uses: the value belongs in the schema, as ``SoftQConfig`` once disagreed with
``conf/algo/soft_q.yaml`` on 10 keys).
"""

import dataclasses
import shutil
from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_dir
from hydra.core.config_store import ConfigStore
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

from blend_rl.config import schema_comments
from blend_rl.schema import register_configs

REPO = Path(__file__).resolve().parents[1]
CONF = REPO / "conf"
GROUPS = sorted(p.name for p in CONF.iterdir() if p.is_dir() and p.name != "hydra")
FILES = [f"{g}/{p.stem}" for g in GROUPS for p in sorted((CONF / g).glob("*.yaml"))]
# Keys whose schema default must stay empty: YAML mappings merge into the default, so each env file spells out its
# whole reward split (a default split would leak into every other split).
MERGED_MAPPINGS = {"subrewards"}


def _own_keys(path: Path) -> dict:
    data = yaml.safe_load(path.read_text()) or {}
    data.pop("defaults", None)
    return data


def _inline(text: str) -> set[str]:
    """Dotted keys whose value is written inline (``{a: 1, b: 2}``): one value, compared whole."""
    out: set[str] = set()

    def walk(node, path):
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                p = f"{path}{k.value}"
                if isinstance(v, yaml.MappingNode) and v.flow_style:
                    out.add(p)
                walk(v, p + ".")

    walk(yaml.compose(text), "")
    return out


def _without_own_keys(text: str) -> str:
    """The file with only its ``# @package`` line and its ``defaults:`` list: what it starts from."""
    out, in_defaults = [], False
    for line in text.splitlines():
        if line.startswith("# @package"):
            out.append(line)
        elif line.startswith("defaults:"):
            in_defaults = True
            out.append(line)
        elif in_defaults and (line.startswith((" ", "\t")) or not line.strip()):
            out.append(line)
        elif line and not line.startswith("#"):
            in_defaults = False
    return "\n".join(out) + "\n"


def _compose(conf: Path, name: str) -> dict:
    group, option = name.split("/")
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        if group == "experiment":
            cfg = compose(config_name="config", overrides=[f"experiment={option}"])
            return OmegaConf.to_container(cfg, resolve=False)
        return OmegaConf.to_container(compose(config_name=name), resolve=False)[group]


def _repeats(own, before, inline=frozenset(), path=""):
    """Dotted keys of ``own`` whose value equals ``before``'s (block mappings compared key by key)."""
    out = []
    for key, value in own.items():
        p = f"{path}{key}"
        there = before.get(key, object()) if isinstance(before, dict) else object()
        whole = p in inline or key in MERGED_MAPPINGS
        if isinstance(value, dict) and isinstance(there, dict) and value and not whole:
            out += _repeats(value, there, inline, p + ".")
        elif value == there:
            out.append(p)
    return out


@pytest.fixture(scope="module")
def bare_conf(tmp_path_factory):
    register_configs()
    root = tmp_path_factory.mktemp("conf") / "conf"
    shutil.copytree(CONF, root)
    return root


@pytest.mark.parametrize("name", FILES)
def test_no_line_repeats_what_the_file_starts_from(name, bare_conf):
    path = CONF / f"{name}.yaml"
    bare = bare_conf / f"{name}.yaml"
    bare.write_text(_without_own_keys(path.read_text()))
    try:
        before = _compose(bare_conf, name)
    finally:
        bare.write_text(path.read_text())
    own = _own_keys(path)
    if name.startswith("experiment/"):
        own.pop("hydra", None)
    else:
        assert _compose(bare_conf, name) == {**before, **_compose(bare_conf, name)}  # the copy is whole again
    repeated = _repeats(own, before, _inline(path.read_text()))
    assert repeated == [], (
        f"conf/{name}.yaml sets {repeated} to the value it has without the line (the schema's default or the file "
        f"it extends): delete the line (a comment the key needs goes on its schema field, as `#:` lines)"
    )


def _schema_files(conf: Path = CONF) -> dict[tuple[str, str], list[str]]:
    """``(group, schema name) -> [option files that start from it]`` (options extending another option excluded)."""
    out: dict[tuple[str, str], list[str]] = {}
    for name in FILES:
        defaults = (yaml.safe_load((conf / f"{name}.yaml").read_text()) or {}).get("defaults", [])
        for item in defaults:
            if isinstance(item, dict):
                for key, value in item.items():
                    if key.startswith("/schema/"):
                        out.setdefault((key.split("@")[0][len("/schema/") :], value), []).append(name)
    return out


def _dead_defaults(conf: Path = CONF) -> list[str]:
    register_configs()
    cs = ConfigStore.instance()
    dead = []
    for (group, schema), files in sorted(_schema_files(conf).items()):
        fields = OmegaConf.to_container(cs.load(f"schema/{group}/{schema}.yaml").node)
        for key in fields:
            if key not in MERGED_MAPPINGS and all(key in _own_keys(conf / f"{f}.yaml") for f in files):
                dead.append(f"schema/{group}/{schema}.{key} (set by {files})")
    return dead


def test_every_schema_default_is_used_by_some_option():
    dead = _dead_defaults()
    assert dead == [], f"schema defaults that every option overrides (move the value into the schema): {dead}"


def test_the_rule_catches_a_repeated_and_a_dead_default(tmp_path):
    """The checks above on a conf/ copy where soft_vi.yaml restates one default and changes another."""
    register_configs()
    conf = tmp_path / "conf"
    shutil.copytree(CONF, conf)
    path = conf / "algo" / "soft_vi.yaml"
    full = path.read_text() + "gamma: 0.99                  # restated\niterations: 61               # changed\n"
    path.write_text(_without_own_keys(full))
    before = _compose(conf, "algo/soft_vi")
    path.write_text(full)
    assert _repeats(_own_keys(path), before) == ["gamma"]  # iterations changes the default: allowed
    # soft_vi.yaml is the only option of SoftVIConfig: a key it sets is a default no config uses
    assert _dead_defaults(conf) == [
        "schema/algo/soft_vi.gamma (set by ['algo/soft_vi'])",
        "schema/algo/soft_vi.iterations (set by ['algo/soft_vi'])",
    ]
    assert _dead_defaults() == []


ROOT_SLOTS = {"env", "algo", "collector", "checkpoint"}  # group slots of the root: their keys come from the groups


@pytest.mark.parametrize("schema", ["base_config", *(f"schema/{g}/{s}" for g, s in sorted(_schema_files()))])
def test_every_schema_key_has_its_comment(schema):
    register_configs()
    node = ConfigStore.instance().load(f"{schema}.yaml").node
    cls = OmegaConf.get_type(node)
    comments = schema_comments(cls)
    missing = [
        f.name
        for f in dataclasses.fields(cls)
        if f.name not in comments
        and f.name not in ROOT_SLOTS
        and not (f.default_factory is not dataclasses.MISSING and dataclasses.is_dataclass(f.default_factory))
    ]
    assert missing == [], f"{cls.__name__} fields without a `#:` comment (train.py --help shows it): {missing}"
