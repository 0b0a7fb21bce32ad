"""Issue 17, items 9 and 10: a config cannot make the CLI do unbounded work (an alias bomb, a huge value) nor print
what is not the config's own short, escaped excerpt (a config linked to a secret file)."""

from __future__ import annotations

import pytest

from pipeline.yamlsafe import MAX_NODES
from tests.faults.conftest import Done, one_line


def _alias_bomb(levels: int) -> str:
    """``levels`` anchors under ingest.source.paths, each a list of nine aliases of the one before: 9**levels
    strings once expanded (9 levels: 387 million) from about 60 bytes per level."""
    lines = ["ingest:", "  source:", "    kind: bag", "    paths:", '      - &l0 ["x","x","x","x","x","x","x","x","x"]']
    for i in range(1, levels):
        lines.append(f"      - &l{i} [" + ",".join([f"*l{i - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


@pytest.mark.fault(item=9, case="YAML alias bomb under ingest.source.paths -> refused before expansion, short line")
def test_alias_bomb_is_refused(done: Done):
    text = _alias_bomb(9)
    assert len(text) < 1000
    done.p.write_run("husky", text)
    for command in ("run", "status", "config"):
        line = one_line(*done.p.cli(command, "husky")[::2])
        assert f"more than {MAX_NODES:,} values" in line and "alias" in line and len(line) < 250, line
    assert done.unchanged()


@pytest.mark.fault(item=9, case="a self-referencing alias (a recursive list) -> refused, no recursion error")
def test_recursive_alias_is_refused(done: Done):
    done.p.write_run("husky", "ingest:\n  source:\n    kind: bag\n    paths: &p [x, *p]\n")
    line = one_line(*done.p.cli("run", "husky")[::2])
    assert "alias" in line
    assert done.unchanged()


@pytest.mark.fault(item=9, case="a 100 kB value in an error -> the line shows a truncated excerpt")
def test_huge_value_is_truncated_in_the_error(done: Done):
    done.husky(old="rotation: yaw", new="rotation: " + "y" * 100_000)
    line = one_line(*done.p.cli("run", "husky")[::2])
    assert "georef.rotation" in line and "yyy" in line and len(line) < 300, len(line)
    assert done.unchanged()


@pytest.mark.fault(item=9, case="a nested list as a value in an error -> a short excerpt of it, not its repr")
def test_nested_value_is_excerpted(done: Done):
    done.husky(old="rotation: yaw", new="rotation: " + "[" * 30 + "1" + "]" * 30)
    line = one_line(*done.p.cli("run", "husky")[::2])
    assert "georef.rotation" in line and len(line) < 300
    assert done.unchanged()


@pytest.mark.fault(item=9, case="anchors and aliases of ordinary size still work")
def test_small_aliases_are_accepted(done: Done):
    cfg = done.p.root / "data" / "runs" / "husky.yaml"
    cfg.write_text(cfg.read_text().replace("gnss: /fix", "gnss: &fix /fix") + "  # the anchor is harmless\n")
    rc, out, err = done.p.cli("config", "husky")
    assert rc == 0, err
    assert "gnss: /fix" in out


SHADOW = ("root:$6$S3CR3TSALT$Zx9hashhashhashhash:19700:0:99999:7:::\n"
          "daemon:*:19700:0:99999:7:::\nalice:$6$An0therS3CR3T$q1w2e3r4:19700:0:99999:7:::\n")


@pytest.mark.parametrize("content,fragments", [
    pytest.param(SHADOW, ("unknown key '<a key of 56 characters>'",), id="shadow-like",
                 marks=pytest.mark.fault(item=10, case="config linked to a shadow-like file -> no line of it echoed")),
    pytest.param("token: S3CR3T-abc\n\tkey: S3CR3T-def\n", ("not valid YAML", "line 2, column 1"), id="yaml-error",
                 marks=pytest.mark.fault(item=10, case="secret file that is invalid YAML -> line/column, no text")),
    pytest.param("S3CR3T_TOKEN_4f9a: S3CR3T-value-0123456789\n", ("unknown key",), id="key-value",
                 marks=pytest.mark.fault(item=10, case="secret file that parses as a mapping -> its value not shown")),
])
def test_config_linked_to_a_secret_does_not_echo_it(done: Done, tmp_path, content, fragments):
    secret = tmp_path / "shadow"
    secret.write_text(content)
    cfg = done.p.root / "data" / "runs" / "husky.yaml"
    cfg.unlink()
    cfg.symlink_to(secret)
    for command in ("run", "status", "config"):
        line = one_line(*done.p.cli(command, "husky")[::2])
        assert all(f in line for f in fragments), line
        assert "S3CR3T-" not in line and "$6$" not in line and "hash" not in line, line
        assert len(line) < 200
    assert done.unchanged()


@pytest.mark.fault(item=10, case="control characters in a config value -> escaped in the error line")
def test_control_characters_are_escaped(done: Done):
    done.husky(old="rotation: yaw", new='rotation: "\\e[31mred\\x01"')
    line = one_line(*done.p.cli("run", "husky")[::2])
    assert "\x1b" not in line and "\x01" not in line and "\\x1b[31mred\\x01" in line, repr(line)
    assert done.unchanged()
