"""One error format on every command (in process, through ``phm.cli.main``): a bad value is
``phm COMMAND: error: --option: value V must ...`` whether argparse, the CLI or the library
found it; a bad key in a file names the file and the key the same way; a bad path names the
path. And every option's help says its default."""

import argparse
import re

import numpy as np
import pytest

from phm.cli import COMMANDS, build_parser, main
from phm.data import Channel, Recording, rebuild_manifest, write_recording

#: The one format of a bad value: the command, the option (or positional) as typed, the value, the rule.
VALUE_ERROR = re.compile(r"^phm [a-z ]+: error: (--[a-z-]+|[A-Z_]+): value .+ (must|is|are|needs|names|lies|exists|does)")

GEARBOX = ["simulate", "gearbox", "--sun-speed-rpm", "490", "--input-torque-nm", "2", "--duration", "0.05"]
CRACK = ["crack", "grow", "--initial-depth", "0.001", "--stress-range-mpa", "300"]


def _table(d):
    path = d / "t.csv"
    path.write_text("recording_id,label_cracked,label_crack_depth_m,f_a\n"
                    "r1,0,0,1.0\nr2,1,0.001,2.0\nr3,0,0,1.1\nr4,1,0.001,2.2\n")
    return path


#: name -> (argv for a folder d, the option the message must name)
BAD_VALUES = {
    "simulate what": (lambda d: ["simulate", "x"], "COMMAND"),
    "crack what": (lambda d: ["crack", "x"], "COMMAND"),
    "dataset what": (lambda d: ["dataset", "x"], "COMMAND"),
    "stiffness preset": (lambda d: ["stiffness", "--preset", "nope"], "--preset"),
    "stiffness crack depth text": (lambda d: ["stiffness", "--crack-depth", "abc"], "--crack-depth"),
    "stiffness crack depth too deep": (lambda d: ["stiffness", "--crack-depth", "0.1"], "--crack-depth"),
    "stiffness method": (lambda d: ["stiffness", "--method", "x"], "--method"),
    "gearbox preset": (lambda d: [*GEARBOX, "--sample-rate", "4000", "--preset", "x", "--output", d / "g.csv"],
                       "--preset"),
    "gearbox sample rate below the mesh": (lambda d: [*GEARBOX, "--sample-rate", "10", "--output", d / "g.csv"],
                                           "--sample-rate"),
    "gearbox temperature": (lambda d: [*GEARBOX, "--sample-rate", "4000", "--temperature-c", "900",
                                       "--output", d / "g.csv"], "--temperature-c"),
    "gearbox plot suffix": (lambda d: [*GEARBOX, "--sample-rate", "4000", "--output", d / "g.csv",
                                       "--plot", d / "g.txt"], "--plot"),
    "ema preset": (lambda d: ["simulate", "ema", "--preset", "x", "--duration", "0.05", "--output", d / "e.csv"],
                   "--preset"),
    "ema mission": (lambda d: ["simulate", "ema", "--mission", "nope", "--duration", "0.05", "--output", d / "e.csv"],
                    "--mission"),
    "ema sample rate": (lambda d: ["simulate", "ema", "--sample-rate", "3000", "--duration", "0.05",
                                   "--output", d / "e.csv"], "--sample-rate"),
    "ema window outside the mission": (lambda d: ["simulate", "ema", "--t-start", "1e9", "--duration", "0.05",
                                                  "--output", d / "e.csv"], "--t-start"),
    "ema seed": (lambda d: ["simulate", "ema", "--seed", "-1", "--duration", "0.05", "--output", d / "e.csv"],
                 "--seed"),
    "life preset": (lambda d: ["simulate", "life", "--preset", "x", "--output", d / "life"], "--preset"),
    "life seed": (lambda d: ["simulate", "life", "--seed", "-3", "--output", d / "life"], "--seed"),
    "life snapshot longer than the mission": (lambda d: ["simulate", "life", "--snapshot-duration", "1e6",
                                                         "--output", d / "life"], "--snapshot-duration"),
    "crack final below initial": (lambda d: [*CRACK, "--final-depth", "0.0005"], "--final-depth"),
    "crack final beyond the section": (lambda d: [*CRACK, "--final-depth", "0.05"], "--final-depth"),
    "crack r ratio": (lambda d: [*CRACK, "--final-depth", "0.002", "--r-ratio", "2"], "--r-ratio"),
    "crack preset": (lambda d: [*CRACK, "--final-depth", "0.002", "--preset", "x"], "--preset"),
    "crack law": (lambda d: [*CRACK, "--final-depth", "0.002", "--law", "x"], "--law"),
    "train task": (lambda d: ["train", _table(d), "--task", "x", "--output", d / "m.skops"], "--task"),
    "train model": (lambda d: ["train", _table(d), "--task", "detection", "--model", "x", "--output", d / "m.skops"],
                    "--model"),
    "train false-alarm rate": (lambda d: ["train", _table(d), "--task", "detection", "--target-false-alarm-rate", "2",
                                          "--output", d / "m.skops"], "--target-false-alarm-rate"),
    "evaluate a table as the model": (lambda d: ["evaluate", _table(d), _table(d)], "MODEL"),
    "generate workers": (lambda d: ["dataset", "generate", "datasets/quickstart.toml", "--workers", "0"], "--workers"),
    "features not a dataset": (lambda d: ["features", d / "nope", "-o", d / "f.parquet"], "DATASET"),
    "features window": (lambda d: ["features", d, "-o", d / "f.parquet", "--window", "-1"], "--window"),
    "features overlap": (lambda d: ["features", d, "-o", d / "f.parquet", "--overlap", "1"], "--overlap"),
    "features gear": (lambda d: ["features", d, "-o", d / "f.parquet", "--gear", "x"], "--gear"),
    "features held-out": (lambda d: ["features", d, "-o", d / "f.parquet", "--held-out", "x"], "--held-out"),
    "rul filter": (lambda d: ["rul", "simulate", "--filter", "x", "--output", d / "r"], "--filter"),
    "rul units": (lambda d: ["rul", "simulate", "--units", "0", "--output", d / "r"], "--units"),
    "rul particles": (lambda d: ["rul", "simulate", "--particles", "0", "--output", d / "r"], "--particles"),
    "rul measurement sigma": (lambda d: ["rul", "simulate", "--measurement-sigma", "-1", "--output", d / "r"],
                              "--measurement-sigma"),
    "rul source": (lambda d: ["rul", d / "nope", "--output", d / "r"], "SOURCE"),
}


def _phm(argv) -> int:
    """``phm ARGV``'s exit code (argparse's own refusals end in SystemExit)."""
    try:
        return main([str(a) for a in argv])
    except SystemExit as stop:
        return stop.code


def _error_line(capsys) -> str:
    """The one ``phm ...: error:`` line (argparse prints the usage above it)."""
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("phm")]
    assert len(lines) == 1, lines
    return lines[0]


@pytest.mark.parametrize("case", BAD_VALUES)
def test_a_bad_value_names_the_option_the_value_and_the_rule(case, tmp_path, capsys):
    argv, option = BAD_VALUES[case]
    assert _phm(argv(tmp_path)) == 2
    line = _error_line(capsys)
    assert VALUE_ERROR.match(line), line
    assert f": error: {option}: value " in line


def test_a_bad_key_in_a_pipeline_file_names_the_file_and_the_key(tmp_path, capsys):
    pipeline = tmp_path / "p.toml"
    pipeline.write_text('name = "p"\noutput = "out"\n[[step]]\nname = "rul"\nkind = "rul"\nunits = 0\n')
    assert _phm(["run", pipeline]) == 2
    assert _error_line(capsys) == f"phm run: error: {pipeline}: step 'rul'.units: value 0 must be in [1, 1000]"


def test_a_bad_key_in_an_import_spec_names_the_file_and_the_key(tmp_path, capsys):
    source, spec = tmp_path / "runs.csv", tmp_path / "spec.toml"
    source.write_text("recording_id,t,ia\nr1,0,1\n")
    spec.write_text("[source]\nsample_rate_hz = -5\n")
    assert _phm(["dataset", "import", source, "-o", tmp_path / "ds", "--spec", spec]) == 2
    assert _error_line(capsys) == (f"phm dataset import: error: spec {spec}: key 'source.sample_rate_hz': value -5 "
                                   "must be > 0.0 Hz")


def _dataset(d):
    """A two-recording dataset folder (no simulator): one sensor channel in m/s^2, one truth channel in N m."""
    d.mkdir()
    for i in range(2):
        channels = {"accel": Channel("accel", "m/s^2", 1000.0, np.arange(100, dtype=np.int16), scale=0.01),
                    "torque": Channel("torque", "N m", 1000.0, np.zeros(100), role="truth")}
        write_recording(Recording(channels, labels={"cracked": bool(i)}, recording_id=f"r{i}"), d / f"r{i}.mcap")
    rebuild_manifest(d)
    return d


def test_dataset_info_lists_the_channels_with_their_units(tmp_path, capsys):
    assert _phm(["dataset", "info", _dataset(tmp_path / "ds")]) == 0
    out = capsys.readouterr().out
    assert "  sensor channels (1): accel [m/s^2]\n" in out and "  truth channels (1): torque [N m]\n" in out


@pytest.mark.parametrize("command", [["dataset", "info"], ["dataset", "verify"], ["dataset", "export", "--csv"],
                                     ["dataset", "index"], ["run"], ["dataset", "generate"]])
def test_a_missing_input_names_the_path(command, tmp_path, capsys):
    missing = tmp_path / "nope.toml"
    assert _phm([*command, missing]) == 2
    assert _error_line(capsys).startswith(f"phm {' '.join(c for c in command if not c.startswith('-'))}: error: "
                                          f"{missing}: ")


def test_a_missing_required_option_is_named_after_the_command(capsys):
    assert _phm(["crack", "grow", "--initial-depth", "0.001"]) == 2
    assert _error_line(capsys) == ("phm crack grow: error: the following arguments are required: --final-depth, "
                                   "--stress-range-mpa")


def _leaf_parsers(parser):
    for action in parser._actions:  # argparse keeps its actions here; there is no public accessor
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _leaf_parsers(sub) if sub.get_default("func") is None else [sub]


def test_every_option_has_help_and_every_optional_value_its_default():
    """A flag says what it does; an option that takes a value and is not required says its default."""
    undocumented = []
    leaves = {parser.prog: parser for name in COMMANDS for parser in _leaf_parsers(build_parser(name))}
    assert len(leaves) >= 15, sorted(leaves)  # every command's full parser was walked, not the listing's stubs
    for parser in leaves.values():
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            text = action.help or ""
            takes_value = action.nargs != 0
            if not text or (takes_value and action.option_strings and not action.required and "default" not in text):
                undocumented.append(f"{parser.prog} {action.option_strings or action.dest}")
    assert not undocumented, undocumented


def test_negative_numbers_in_e_notation_are_values_not_options():
    """``--sun-speed-rpm -5e3`` is a reversed speed (argparse alone takes it for an option)."""
    args = build_parser("simulate").parse_args(["simulate", "gearbox", "--sun-speed-rpm", "-5e3", "--input-torque-nm", "-1.5E-1",
                                      "--duration", "0.1", "--sample-rate", "8000", "--output", "x.csv"])
    assert (args.sun_speed_rpm, args.input_torque_nm) == (-5000.0, -0.15)
