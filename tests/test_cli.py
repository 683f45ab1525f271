import argparse
import subprocess
import sys

from otil.cli import main


def test_rewards_demo_ranks_the_expert_like_agent_first(capsys):
    assert main(["rewards-demo", "--T", "60"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line for line in out.splitlines() if line.split() and line.split()[0] in ("otil", "pwil", "sil")}
    assert set(rows) == {"otil", "pwil", "sil"}
    for line in rows.values():
        sums = [float(tok) for tok in line.split()[1:] if tok.replace(".", "").replace("-", "").isdigit()]
        assert len(sums) == 3 and sums[0] > max(sums[1:]) + 1e-3 * abs(sums[0]), line  # strictly first: ties fail


def test_presets_table(capsys):
    assert main(["presets", "--pixels"]) == 0
    assert "target_encoder" in capsys.readouterr().out


def test_console_script_help():
    out = subprocess.run([sys.executable, "-m", "otil.cli", "--help"], capture_output=True, text=True, check=True, timeout=120).stdout
    assert "rewards-demo" in out and "presets" in out


def test_every_subcommand_help_reads_cleanly():
    """argparse %-formats argument help but prints descriptions as written: a doubled %% there shows up doubled."""
    import argparse

    from otil.cli import build_parser

    parser = build_parser()
    (subs,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    assert len(subs.choices) > 5
    for name, sub in subs.choices.items():
        text = sub.format_help()
        assert "%%" not in text and "%(" not in text, name


def test_every_commands_help_wraps_its_prose_and_keeps_its_examples(monkeypatch, capsys):
    from otil.cli import build_parser

    monkeypatch.setenv("COLUMNS", "80")
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name, parser in sub.choices.items():
        text = parser.format_help()
        prose = [ln for ln in text.splitlines() if ln and not ln.startswith(" ")]
        assert all(len(ln) <= 80 for ln in prose), (name, max(prose, key=len))
    assert "  otil expert --env dmc:walker_walk --backbone ddpg" in sub.choices["expert"].format_help()


def test_the_cli_page_fits_its_width(monkeypatch):
    # docs/cli.md shows every --help at 100 columns (docs/hooks.py): no line of it may be wider, examples included
    from otil.cli import build_parser

    monkeypatch.setenv("COLUMNS", "100")
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    wide = [(name, ln) for name, p in sub.choices.items() for ln in p.format_help().splitlines() if len(ln) > 100]
    assert not wide, wide


def test_every_command_ends_its_help_with_examples_that_parse():
    import shlex

    from otil.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sp in sub.choices.items():
        lines = [ln.split("#")[0].strip() for ln in (sp.epilog or "").splitlines() if ln.strip().startswith("otil ")]
        assert any(ln.startswith(f"otil {name}") for ln in lines), f"otil {name} --help has no example"
        for ln in lines:
            if "..." in ln or "\\" in ln:  # an abridged or continued line
                continue
            for command in ln.split("&&"):  # a full command line: it must be one the parser takes
                parser.parse_args(shlex.split(command)[1:])
