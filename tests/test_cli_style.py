"""One CLI style: every option documented, one default for the shared options, bad options
reported as one line with exit 2 (as bad files are)."""

from __future__ import annotations

import subprocess
import sys

import click

from hybridauv.cli.main import main
from hybridauv.cli.options import DEFAULT_FORMATS


def _commands(group=main, path=("hybridauv",)):
    for name, cmd in group.commands.items():
        if isinstance(cmd, click.Group):
            yield from _commands(cmd, (*path, name))
        else:
            yield " ".join((*path, name)), cmd


def test_every_option_has_help_and_shared_options_one_default():
    undocumented, formats, progress, outs = [], {}, [], {}
    for name, cmd in _commands():
        for p in cmd.params:
            if isinstance(p, click.Option) and not p.hidden:
                if not p.help:
                    undocumented.append(f"{name} {p.opts[0]}")
                if p.name == "formats":
                    formats[name] = p.default
                if p.name == "progress":
                    progress.append(name)
                if p.name == "out" and isinstance(p.type, click.Path) and not p.type.file_okay:
                    outs[name] = (p.default, p.help, p.required)
    assert not undocumented, undocumented
    assert len(formats) >= 6 and set(formats.values()) == {DEFAULT_FORMATS}, formats
    # every command that runs longer than a few seconds shows its progress
    assert {f"hybridauv {c}" for c in ("montecarlo", "tune", "reproduce", "sensitivity", "sil",
                                                                   "run", "compare")} <= set(progress)
    # every results folder is optional and defaults to results/<command>[/<subject>] (reproduce:
    # the report in results; export-rosbag: next to its recording)
    for name, (default, text, required) in outs.items():
        command = name.split()[-1]
        if command == "reproduce":
            assert default == "results", (name, default)
        elif command != "export-rosbag":
            assert not required and default is None and f"(default results/{command}" in text, (name, text)
    assert len(outs) >= 8, outs


def test_a_bad_option_is_one_line_and_exit_2():
    for args, words in ((["run", "fig7_depth_sine", "--bogus"], "No such option '--bogus'"),
                        (["sil", "fig7_depth_sine", "--controller", "msc", "--rate", "fast"], "'fast' is not a valid"),
                        (["onboard"], "Missing option '--controller'")):
        proc = subprocess.run([sys.executable, "-m", "hybridauv.cli.main", *args], capture_output=True, text=True,
                              timeout=120)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
        assert words in lines[0] and "--help" in lines[0]
