"""``fdn <command> --help`` reads as plain text: no RST markup, counts with the right plural."""

from __future__ import annotations

import argparse

import pytest

from estimator.commands import cli_description, count_noun
from fdn_env.cli import COMMANDS, build_parser


def subcommand_helps() -> dict[str, str]:
    """``--help`` text of every registered subcommand (and of ``fdn`` itself under ``""``)."""
    parser = build_parser()
    helps = {"": parser.format_help()}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps.update({name: sub.format_help() for name, sub in action.choices.items()})
    return helps


def test_every_command_help_is_free_of_rst_markup():
    helps = subcommand_helps()
    assert set(COMMANDS) <= set(helps)
    for name, text in helps.items():
        for markup in ("``", ":func:", ":class:", ":mod:", ":meth:"):
            assert markup not in text, f"fdn {name} --help shows {markup!r}:\n{text}"
    assert "fdn simulate: generate" in helps["simulate"]
    assert "--backend ray" in helps["simulate"] and "manifest.json" in helps["simulate"]


def test_cli_description_strips_literals_and_roles_but_keeps_layout():
    doc = """``fdn x``: do :func:`~pkg.mod.thing` with :class:`Foo`.

    fdn x --out DIR

1. a ``--flag`` item;
2. another.
"""
    assert cli_description(doc) == "fdn x: do thing with Foo.\n\n    fdn x --out DIR\n\n1. a --flag item;\n2. another."
    assert cli_description(None) == ""


@pytest.mark.parametrize(("n", "expected"), [(0, "0 episodes"), (1, "1 episode"), (2, "2 episodes")])
def test_count_noun(n, expected):
    assert count_noun(n, "episode") == expected


def test_simulate_reports_one_episode_and_one_worker_in_the_singular(monkeypatch, tmp_path, capsys):
    import fdn_env.generate as generate
    from estimator.testing import synthetic_episode
    from fdn_env.cli import main

    real_generate = generate.generate_dataset

    def one_fake_episode(directory, specs, **kwargs):
        def episode_fn(seed, session, seconds=None):
            return synthetic_episode(200, seed=seed, session=session)

        return real_generate(directory, specs, workers=1, episode_fn=episode_fn, progress=False, summary=False)

    monkeypatch.setattr(generate, "generate_dataset", one_fake_episode)
    assert main(["simulate", "--out", str(tmp_path / "ds"), "--episodes", "1", "--seconds", "2", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "wrote 1 episode (" in printed and "with 1 worker (" in printed, printed
